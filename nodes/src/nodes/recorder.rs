//! The recorder node: the suite's topics (all, or a list) into a rosbag2 bag. Messages are
//! taken from DDS on the node's thread and handed, unbounded, to a writer thread, so a slow
//! disk delays the bag but never drops a message; a write error (a full or unwritable disk)
//! stops the recorder with that error and leaves the other nodes running. SIGINT or SIGTERM
//! closes the bag properly.

use super::{shutdown_signal, NodeError};
use crate::bag::codec::{self, Kind, Stamped};
use crate::bag::{BagError, BagMessage, BagOptions, BagWriter, Storage, TopicInfo};
use crate::ros::params::NodeParams;
use crate::ros::{qos, RosNode};
use crate::topics::{SuiteTopic, SUITE_TOPICS};
use futures::stream::{BoxStream, SelectAll};
use futures::StreamExt;
use pe_hybrid_msgs::*;
use ros2_client::Subscription;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

/// The chunk compression of an MCAP bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    /// None (also `compression:=` with no value).
    #[serde(alias = "")]
    None,
    Zstd,
}

/// The recorder's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderParams {
    /// The bag directory; empty: `rosbag2_<date>-<time>` in the working directory.
    pub output: String,
    /// Topics to record (relative to the namespace, or absolute); empty: all of the suite's.
    pub topics: Vec<String>,
    /// `mcap` or `sqlite3`.
    pub storage: Storage,
    /// `none` or `zstd` (MCAP chunk compression).
    pub compression: Compression,
    /// Split into a new file after this many bytes (0: never).
    pub max_bag_size: u64,
    /// Split into a new file after this many seconds (0: never).
    pub max_bag_duration: f64,
    /// Log progress this often [s] (0: never).
    pub progress_period: f64,
}

impl Default for RecorderParams {
    fn default() -> Self {
        Self {
            output: String::new(),
            topics: vec![],
            storage: Storage::Mcap,
            compression: Compression::None,
            max_bag_size: 0,
            max_bag_duration: 0.0,
            progress_period: 10.0,
        }
    }
}

impl NodeParams for RecorderParams {
    fn validate(&self) -> Result<(), String> {
        if self.compression == Compression::Zstd && self.storage != Storage::Mcap {
            return Err("parameter `compression` = \"zstd\" needs `storage` = \"mcap\"".into());
        }
        for (k, v) in [
            ("max_bag_duration", self.max_bag_duration),
            ("progress_period", self.progress_period),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("parameter `{k}` = {v} must be finite and >= 0"));
            }
        }
        if let Some(t) = self.topics.iter().find(|t| t.trim().is_empty()) {
            return Err(format!("parameter `topics` holds an empty name: {t:?}"));
        }
        Ok(())
    }
}

impl RecorderParams {
    fn options(&self) -> BagOptions {
        BagOptions {
            storage: self.storage,
            zstd: self.compression == Compression::Zstd,
            max_bag_size: self.max_bag_size,
            max_bag_duration: self.max_bag_duration,
            ..BagOptions::default()
        }
    }

    fn output_dir(&self) -> PathBuf {
        if self.output.is_empty() {
            PathBuf::from(
                chrono::Local::now()
                    .format("rosbag2_%Y_%m_%d-%H_%M_%S")
                    .to_string(),
            )
        } else {
            PathBuf::from(&self.output)
        }
    }
}

/// What the subscriptions yield: a message ready for the bag, or a sample that did not
/// decode (counted and reported, not dropped silently).
enum Taken {
    Message(BagMessage),
    Undecodable(usize, String),
}

/// How often the bag writer ends its chunk (MCAP) or transaction (sqlite3), so that what a
/// killed recorder leaves reads up to this long before the kill.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn stream_of<M>(sub: &Subscription<M>, topic: usize) -> BoxStream<'_, Taken>
where
    M: DeserializeOwned + Serialize + Stamped + Send + Sync + 'static,
{
    sub.async_stream()
        .map(move |r| {
            let log_time = now_ns();
            match r
                .map_err(|e| format!("{e:?}"))
                .and_then(|(m, _)| codec::encode(&m).map(|data| (data, codec::stamp_ns(&m))))
            {
                Ok((data, publish_time)) => Taken::Message(BagMessage {
                    topic,
                    log_time,
                    publish_time,
                    data,
                }),
                Err(e) => Taken::Undecodable(topic, e),
            }
        })
        .boxed()
}

macro_rules! any_sub {
    ($($t:ident),*) => {
        /// One subscription of whichever suite type.
        enum AnySub {
            $($t(Subscription<$t>)),*
        }

        impl AnySub {
            fn new(ros: &mut RosNode<RecorderParams>, t: &SuiteTopic) -> Result<Self, String> {
                let q = if t.qos.transient_local { qos::latched_depth(t.recorder_depth) } else { qos::reliable(t.recorder_depth) };
                Ok(match t.kind {
                    $(Kind::$t => AnySub::$t(ros.subscription(t.name, q)?)),*
                })
            }

            fn stream(&self, topic: usize) -> BoxStream<'_, Taken> {
                match self {
                    $(AnySub::$t(s) => stream_of(s, topic)),*
                }
            }
        }
    };
}
crate::with_suite_types!(any_sub);

/// The suite topics `wanted` names (all when empty), each with its absolute name; an unknown
/// name is an error listing the known ones.
pub fn select_topics(
    wanted: &[String],
    resolve: impl Fn(&str) -> Result<String, String>,
) -> Result<Vec<(String, SuiteTopic)>, String> {
    let all: Vec<(String, SuiteTopic)> = SUITE_TOPICS
        .iter()
        .map(|t| Ok((resolve(t.name)?, *t)))
        .collect::<Result<_, String>>()?;
    if wanted.is_empty() {
        return Ok(all);
    }
    let mut out: Vec<(String, SuiteTopic)> = Vec::new();
    for w in wanted {
        let abs = resolve(w.trim())?;
        let t = all.iter().find(|(a, _)| *a == abs).ok_or_else(|| {
            format!(
                "parameter `topics`: `{w}` ({abs}) is not one of the suite's topics: {}",
                all.iter()
                    .map(|(a, _)| a.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
        if !out.iter().any(|(a, _)| *a == abs) {
            out.push(t.clone());
        }
    }
    Ok(out)
}

/// What the writer thread reports back when it stops.
type WriterResult = Result<crate::bag::metadata::MetadataFile, BagError>;

pub async fn run() -> Result<(), NodeError> {
    let mut ros =
        RosNode::<RecorderParams>::start("recorder", "/pe_arm").map_err(NodeError::Config)?;
    let params = ros.params();
    let log = ros.logger.clone();
    let names = &ros.names;
    let selected = select_topics(&params.topics, |n| {
        names.resolve(n).map_err(|e| e.to_string())
    })
    .map_err(NodeError::Config)?;
    let dir = params.output_dir();
    let mut writer = BagWriter::create(&dir, params.options())
        .map_err(|e| NodeError::Config(format!("bag: {e}")))?;
    let mut subs = Vec::new();
    for (abs, t) in &selected {
        let info =
            TopicInfo::known(abs, &t.kind.type_name(), vec![t.qos]).map_err(NodeError::Config)?;
        writer
            .add_topic(info)
            .map_err(|e| NodeError::Config(format!("bag: {e}")))?;
        subs.push(AnySub::new(&mut ros, t).map_err(NodeError::Config)?);
    }
    ros.spin().map_err(NodeError::Runtime)?;
    let topic_names: Vec<String> = selected.iter().map(|(a, _)| a.clone()).collect();
    log.info(&format!(
        "recording {} topics into {} ({}{})",
        selected.len(),
        dir.display(),
        params.storage.identifier(),
        if params.compression == Compression::Zstd {
            ", zstd"
        } else {
            ""
        }
    ));

    // The writer thread: an unbounded queue, so nothing is dropped while the disk is slow.
    let (tx, rx) = mpsc::channel::<BagMessage>();
    let (done_tx, mut done_rx) = tokio::sync::oneshot::channel::<WriterResult>();
    let thread = std::thread::Builder::new()
        .name("bag writer".into())
        .spawn(move || {
            let result = (|| {
                // Every FLUSH_PERIOD the chunk or transaction in progress is ended: a
                // recorder killed, or a power cut, loses at most that much.
                let mut flush_at = Instant::now() + FLUSH_PERIOD;
                loop {
                    match rx.recv_timeout(flush_at.saturating_duration_since(Instant::now())) {
                        Ok(m) => writer.write(&m)?,
                        Err(mpsc::RecvTimeoutError::Timeout) => {}
                        Err(mpsc::RecvTimeoutError::Disconnected) => break,
                    }
                    if Instant::now() >= flush_at {
                        writer.flush()?;
                        flush_at = Instant::now() + FLUSH_PERIOD;
                    }
                }
                writer.close()
            })();
            let _ = done_tx.send(result);
        })
        .map_err(|e| NodeError::Runtime(format!("cannot start the bag writer thread: {e}")))?;

    let mut streams: SelectAll<BoxStream<'_, Taken>> = SelectAll::new();
    for (i, s) in subs.iter().enumerate() {
        streams.push(s.stream(i));
    }
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let mut received = vec![0u64; selected.len()];
    let mut undecodable = vec![0u64; selected.len()];
    let started = Instant::now();
    let mut progress =
        tokio::time::interval(Duration::from_secs_f64(params.progress_period.max(0.1)));
    progress.tick().await;
    let mut early: Option<WriterResult> = None;
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            r = &mut done_rx => {
                early = Some(r.unwrap_or_else(|_| Err(BagError::Usage("the bag writer thread stopped".into()))));
                break;
            }
            Some(t) = streams.next() => match t {
                Taken::Message(m) => {
                    received[m.topic] += 1;
                    if tx.send(m).is_err() {
                        // The writer stopped: its result says why.
                        continue;
                    }
                }
                Taken::Undecodable(i, e) => {
                    if undecodable[i] == 0 {
                        log.warn(&format!("{}: a sample did not decode ({e}); counting them", topic_names[i]));
                    }
                    undecodable[i] += 1;
                }
            },
            _ = progress.tick(), if params.progress_period > 0.0 => {
                log.info(&format!(
                    "recorded {} messages in {:.0} s",
                    received.iter().sum::<u64>(),
                    started.elapsed().as_secs_f64()
                ));
            }
        }
    }
    drop(streams);
    drop(tx);
    let result = match early {
        Some(r) => r,
        None => {
            let _ = thread.join();
            done_rx
                .await
                .unwrap_or_else(|_| Err(BagError::Usage("the bag writer thread panicked".into())))
        }
    };
    let per_topic: Vec<String> = topic_names
        .iter()
        .zip(&received)
        .zip(&undecodable)
        .map(|((n, r), u)| {
            if *u > 0 {
                format!("{n} {r} ({u} undecodable)")
            } else {
                format!("{n} {r}")
            }
        })
        .collect();
    match result {
        Ok(meta) => {
            let info = &meta.rosbag2_bagfile_information;
            log.info(&format!(
                "bag {} closed: {} messages in {} file(s); {}",
                dir.display(),
                info.message_count,
                info.files.len(),
                per_topic.join(", ")
            ));
            if undecodable.iter().any(|&u| u > 0) {
                return Err(NodeError::Runtime(
                    "some samples did not decode (see above)".into(),
                ));
            }
            Ok(())
        }
        Err(e) => {
            log.error(&format!("recording stopped: {e}"));
            Err(NodeError::Runtime(format!("bag {}: {e}", dir.display())))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve(n: &str) -> Result<String, String> {
        Ok(if n.starts_with('/') {
            n.to_string()
        } else {
            format!("/pe_arm/{n}")
        })
    }

    #[test]
    fn topics_select_by_relative_or_absolute_name_and_unknown_ones_are_named() {
        let all = select_topics(&[], resolve).unwrap();
        assert_eq!(all.len(), SUITE_TOPICS.len());
        assert_eq!(all[0].0, "/pe_arm/joint_states");
        let some = select_topics(
            &[
                "joint_states".into(),
                "/pe_arm/pam/state".into(),
                "joint_states".into(),
            ],
            resolve,
        )
        .unwrap();
        assert_eq!(
            some.iter().map(|t| t.0.as_str()).collect::<Vec<_>>(),
            ["/pe_arm/joint_states", "/pe_arm/pam/state"]
        );
        let e = select_topics(&["/map".into()], resolve).unwrap_err();
        assert!(
            e.contains("`/map`") && e.contains("/pe_arm/joint_states"),
            "{e}"
        );
    }

    #[test]
    fn bad_parameters_are_named() {
        use crate::ros::params::load;
        let ok = RecorderParams::default();
        assert!(ok.validate().is_ok());
        // As `-p key:=value` gives them, checked where the node checks them.
        let with = |sets: &[(&str, &str)]| {
            let sets: Vec<(String, String)> = sets
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            load::<RecorderParams>(&[], &sets, "/pe_arm/recorder", "recorder").map(|(p, _)| p)
        };
        for (sets, key) in [
            (&[("storage", "rosbag1")][..], "storage"),
            (&[("compression", "lz4")][..], "compression"),
            (
                &[("storage", "sqlite3"), ("compression", "zstd")][..],
                "compression",
            ),
            (&[("max_bag_duration", "-1.0")][..], "max_bag_duration"),
            (&[("topics", "[' ']")][..], "topics"),
        ] {
            let e = with(sets).unwrap_err().to_string();
            assert!(e.contains(key), "{sets:?}: {e}");
        }
        assert_eq!(
            with(&[("compression", "")]).unwrap().compression,
            Compression::None
        );
        assert_eq!(
            with(&[("storage", "sqlite3")]).unwrap().storage,
            Storage::Sqlite3
        );
        assert!(ok.output_dir().to_string_lossy().starts_with("rosbag2_20"));
    }
}
