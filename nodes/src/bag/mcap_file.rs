//! One MCAP file as rosbag2's `mcap` storage plugin writes it: profile `ros2`, `ros2msg`
//! schemas, `cdr` channels carrying `offered_qos_profiles` and `topic_type_hash`, and the
//! `rosbag2` metadata record (`serialized_metadata`, `ROS_DISTRO`).

use super::{BagError, BagMessage, OfferedQos, TopicInfo};
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Writes one `.mcap` file.
pub struct McapFile {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<usize, u16>,
    schemas: HashMap<String, u16>,
    bytes: u64,
}

impl McapFile {
    pub fn create(path: &Path, zstd: bool) -> Result<Self, BagError> {
        let file =
            File::create(path).map_err(|e| BagError::io(path, format!("cannot create: {e}")))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("pe_hybrid ", env!("CARGO_PKG_VERSION")))
            .compression(zstd.then_some(mcap::Compression::Zstd))
            .chunk_size(Some(1 << 20));
        let writer = options
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(|e| BagError::io_chain(path, &e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            bytes: 0,
        })
    }

    pub fn add_topic(&mut self, index: usize, t: &TopicInfo) -> Result<(), BagError> {
        let schema = match self.schemas.get(&t.type_name) {
            Some(&id) => id,
            None => {
                let id = self
                    .writer
                    .add_schema(&t.type_name, "ros2msg", t.definition.as_bytes())
                    .map_err(|e| BagError::io_chain(&self.path, &e))?;
                self.schemas.insert(t.type_name.clone(), id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert(
            "offered_qos_profiles".to_string(),
            OfferedQos::list_to_yaml_text(&t.offered_qos),
        );
        if !t.type_hash.is_empty() {
            meta.insert("topic_type_hash".to_string(), t.type_hash.clone());
        }
        let id = self
            .writer
            .add_channel(schema, &t.name, "cdr", &meta)
            .map_err(|e| BagError::io_chain(&self.path, &e))?;
        self.channels.insert(index, id);
        Ok(())
    }

    pub fn write(&mut self, m: &BagMessage, sequence: u32) -> Result<(), BagError> {
        let channel_id = *self
            .channels
            .get(&m.topic)
            .ok_or_else(|| BagError::Usage(format!("topic {} was not added", m.topic)))?;
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        self.writer
            .write_to_known_channel(&header, &m.data)
            .map_err(|e| BagError::io_chain(&self.path, &e))?;
        self.bytes += m.data.len() as u64 + 31;
        Ok(())
    }

    /// Bytes of messages so far (what a size split goes by).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Writes the `rosbag2` metadata record and the summary, and flushes to disk.
    pub fn finish(mut self, metadata_yaml: &str, ros_distro: &str) -> Result<(), BagError> {
        let mut metadata = BTreeMap::new();
        metadata.insert("serialized_metadata".to_string(), metadata_yaml.to_string());
        metadata.insert("ROS_DISTRO".to_string(), ros_distro.to_string());
        self.writer
            .write_metadata(&Metadata {
                name: "rosbag2".into(),
                metadata,
            })
            .map_err(|e| BagError::io_chain(&self.path, &e))?;
        self.writer
            .finish()
            .map_err(|e| BagError::io_chain(&self.path, &e))?;
        let file = self
            .writer
            .into_inner()
            .into_inner()
            .map_err(|e| BagError::io(&self.path, e.error()))?;
        file.sync_all()
            .map_err(|e| BagError::io_chain(&self.path, &e))
    }
}

/// The topics and messages of one `.mcap` file, messages in log-time order.
pub fn read(path: &Path) -> Result<(Vec<TopicInfo>, Vec<BagMessage>), BagError> {
    let bytes = std::fs::read(path).map_err(|e| BagError::io(path, format!("cannot read: {e}")))?;
    if bytes.len() < 8 || &bytes[..8] != b"\x89MCAP0\r\n" {
        return Err(BagError::corrupt(
            path,
            "no MCAP magic at the start (not an MCAP file)",
        ));
    }
    let mut topics: Vec<TopicInfo> = Vec::new();
    let mut by_channel: HashMap<u16, usize> = HashMap::new();
    let mut messages = Vec::new();
    let mut add = |c: &mcap::Channel<'_>, topics: &mut Vec<TopicInfo>| {
        *by_channel.entry(c.id).or_insert_with(|| {
            topics.push(topic_of(c));
            topics.len() - 1
        })
    };
    // Every channel, also those without messages, is in the summary of a closed file.
    if let Ok(Some(summary)) = mcap::Summary::read(&bytes) {
        let mut ids: Vec<_> = summary.channels.keys().copied().collect();
        ids.sort();
        for id in ids {
            add(&summary.channels[&id], &mut topics);
        }
    }
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| BagError::corrupt(path, e))?;
    for (i, m) in stream.enumerate() {
        let m = m.map_err(|e| {
            BagError::corrupt(
                path,
                format!("after {i} messages: {e} (truncated or damaged file?)"),
            )
        })?;
        let topic = add(&m.channel, &mut topics);
        if m.channel.message_encoding != "cdr" {
            return Err(BagError::corrupt(
                path,
                format!(
                    "topic {} is encoded `{}`, not cdr",
                    m.channel.topic, m.channel.message_encoding
                ),
            ));
        }
        messages.push(BagMessage {
            topic,
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: m.data.into_owned(),
        });
    }
    // A file that stops without its footer was not closed (the recorder was killed).
    if mcap::read::footer(&bytes).is_err() {
        return Err(BagError::corrupt(
            path,
            format!("the file ends without its MCAP footer after {} messages (truncated, or the recorder did not close it)", messages.len()),
        ));
    }
    messages.sort_by_key(|m| m.log_time);
    Ok((topics, messages))
}

fn topic_of(c: &mcap::Channel<'_>) -> TopicInfo {
    let schema = c.schema.as_ref();
    TopicInfo {
        name: c.topic.clone(),
        type_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
        offered_qos: c
            .metadata
            .get("offered_qos_profiles")
            .map(|s| OfferedQos::list_from_yaml(&serde_yaml::Value::String(s.clone())))
            .unwrap_or_default(),
        type_hash: c
            .metadata
            .get("topic_type_hash")
            .cloned()
            .unwrap_or_default(),
        definition: schema
            .map(|s| String::from_utf8_lossy(&s.data).into_owned())
            .unwrap_or_default(),
    }
}
