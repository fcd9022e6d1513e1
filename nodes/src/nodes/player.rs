//! Replay of a bag onto its topics (`pe_bag play`): at the recorded rate (scaled by `rate`)
//! or as fast as possible, topics renamed by remapping, so a recorded run drives the
//! controllers or a plot again. Every message is decoded before it is sent: a bag message
//! that is not what its type says stops the replay naming it.

use super::{shutdown_signal, NodeError};
use crate::bag::codec::{self, Kind};
use crate::bag::{BagReader, TopicInfo};
use crate::ros::args::RosArgs;
use crate::ros::params::NoParams;
use crate::ros::{qos, RosNode};
use pe_hybrid_msgs::*;
use ros2_client::Publisher;
use serde::{de::DeserializeOwned, Serialize};
use std::path::Path;
use std::time::Duration;

/// How to play.
#[derive(Debug, Clone, PartialEq)]
pub struct PlayOptions {
    /// Speed factor on the recorded timing; `None`: as fast as possible.
    pub rate: Option<f64>,
    /// `from:=to` topic renames (absolute names).
    pub remaps: Vec<(String, String)>,
    /// Only these topics (absolute names as recorded); empty: all.
    pub topics: Vec<String>,
    /// Wait this long after creating the publishers, for subscribers to match [s].
    pub delay: f64,
    /// Keep the publishers this long after the last message, for reliable delivery [s].
    pub linger: f64,
}

/// What a replay did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PlayReport {
    pub bag: String,
    pub published: u64,
    /// Per published topic: (name it was sent on, count).
    pub topics: Vec<(String, u64)>,
    /// Topics not sent: their type is not one of the suite's (name, type).
    pub skipped: Vec<(String, String)>,
    pub seconds: f64,
    pub interrupted: bool,
}

fn send<M: DeserializeOwned + Serialize + std::fmt::Debug>(
    p: &Publisher<M>,
    data: &[u8],
) -> Result<(), String> {
    let mut m: M = codec::decode(data)?;
    // A reliable writer whose history is full of unacknowledged samples makes us wait
    // (20 ms per try) until the slowest subscriber catches up; give up after 10 s.
    for _ in 0..500 {
        match p.publish(m) {
            Ok(()) => return Ok(()),
            Err(ros2_client::WriteError::WouldBlock { data }) => m = data,
            Err(e) => return Err(format!("publish: {e:?}")),
        }
    }
    Err("publish: subscribers did not acknowledge for 10 s".into())
}

macro_rules! any_pub {
    ($($t:ident),*) => {
        /// One publisher of whichever suite type.
        enum AnyPub {
            $($t(Publisher<$t>)),*
        }

        impl AnyPub {
            fn new(ros: &mut RosNode<NoParams>, name: &str, kind: Kind, t: &TopicInfo, fast: bool) -> Result<Self, String> {
                // As offered when recorded; a bag without QoS gets the suite's (the plan latched).
                let latched = if t.offered_qos.is_empty() {
                    kind == Kind::HybridTrajectory
                } else {
                    t.offered_qos.iter().any(|q| q.transient_local)
                };
                // As fast as possible, a stream keeps all it sends until acknowledged, so the
                // player waits for its slowest subscriber instead of dropping (a KEEP_LAST
                // writer keeps only its depth).
                let q = match (latched, fast) {
                    (true, _) => qos::latched(),
                    (false, false) => qos::stream(),
                    (false, true) => qos::paced_by_readers(),
                };
                Ok(match kind {
                    $(Kind::$t => AnyPub::$t(ros.publisher(name, q)?)),*
                })
            }

            fn send(&self, data: &[u8]) -> Result<(), String> {
                match self {
                    $(AnyPub::$t(p) => send(p, data)),*
                }
            }
        }
    };
}
crate::with_suite_types!(any_pub);

/// Parses `from:=to`.
pub fn parse_remap(s: &str) -> Result<(String, String), String> {
    match s.split_once(":=") {
        Some((a, b)) if a.starts_with('/') && b.starts_with('/') && b.len() > 1 => Ok((a.into(), b.into())),
        _ => Err(format!("remap `{s}`: give FROM:=TO with absolute topic names, e.g. /pe_arm/joint_states:=/replay/joint_states")),
    }
}

pub async fn play(bag: &Path, opts: &PlayOptions, args: &RosArgs) -> Result<PlayReport, NodeError> {
    if let Some(r) = opts.rate {
        if !(r.is_finite() && r > 0.0) {
            return Err(NodeError::Config(format!("--rate {r} must be > 0")));
        }
    }
    let mut reader = BagReader::open(bag).map_err(|e| NodeError::Config(e.to_string()))?;
    let messages = reader
        .read_all()
        .map_err(|e| NodeError::Config(e.to_string()))?;
    for d in &reader.damage {
        eprintln!("warning: {d}");
    }
    if let Some(t) = opts
        .topics
        .iter()
        .find(|t| !reader.topics.iter().any(|x| &x.name == *t))
    {
        return Err(NodeError::Config(format!(
            "--topics: `{t}` is not in the bag (it has {})",
            reader
                .topics
                .iter()
                .map(|t| t.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    if let Some((from, _)) = opts
        .remaps
        .iter()
        .find(|(f, _)| !reader.topics.iter().any(|x| &x.name == f))
    {
        return Err(NodeError::Config(format!(
            "--remap: `{from}` is not a topic of the bag"
        )));
    }
    let mut ros =
        RosNode::<NoParams>::start_with("pe_bag_player", "/", args).map_err(NodeError::Config)?;
    let log = ros.logger.clone();
    let mut report = PlayReport {
        bag: bag.display().to_string(),
        ..PlayReport::default()
    };
    let mut pubs: Vec<Option<(AnyPub, usize)>> = Vec::new();
    for t in &reader.topics {
        let wanted = opts.topics.is_empty() || opts.topics.contains(&t.name);
        let kind = Kind::from_type_name(&t.type_name);
        match (wanted, kind) {
            (true, Some(kind)) => {
                let name = opts
                    .remaps
                    .iter()
                    .find(|(f, _)| *f == t.name)
                    .map_or(t.name.clone(), |(_, to)| to.clone());
                let p = AnyPub::new(&mut ros, &name, kind, t, opts.rate.is_none())
                    .map_err(NodeError::Config)?;
                report.topics.push((name, 0));
                pubs.push(Some((p, report.topics.len() - 1)));
            }
            (true, None) => {
                log.warn(&format!(
                    "not replaying {} ({}): not a type of the suite",
                    t.name, t.type_name
                ));
                report.skipped.push((t.name.clone(), t.type_name.clone()));
                pubs.push(None);
            }
            (false, _) => pubs.push(None),
        }
    }
    ros.spin().map_err(NodeError::Runtime)?;
    tokio::time::sleep(Duration::from_secs_f64(opts.delay.max(0.0))).await;
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let start = tokio::time::Instant::now();
    let t0 = messages.first().map_or(0, |m| m.log_time);
    for (i, m) in messages.iter().enumerate() {
        let Some(Some((p, slot))) = pubs.get(m.topic) else {
            continue;
        };
        match opts.rate {
            Some(rate) => {
                let at = start + Duration::from_secs_f64((m.log_time - t0) as f64 * 1e-9 / rate);
                tokio::select! {
                    _ = &mut shutdown => { report.interrupted = true; break; }
                    _ = tokio::time::sleep_until(at) => {}
                }
            }
            None if i % 256 == 0 => tokio::task::yield_now().await,
            None => {}
        }
        p.send(&m.data).map_err(|e| {
            NodeError::Runtime(format!(
                "{}: message {i} on {}: {e}",
                bag.display(),
                reader.topics[m.topic].name
            ))
        })?;
        report.topics[*slot].1 += 1;
        report.published += 1;
    }
    report.seconds = start.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_secs_f64(opts.linger.max(0.0))).await;
    Ok(report)
}
