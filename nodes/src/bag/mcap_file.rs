//! One MCAP file as rosbag2's `mcap` storage plugin writes it: profile `ros2`, `ros2msg`
//! schemas, `cdr` channels carrying `offered_qos_profiles` and `topic_type_hash`, and the
//! `rosbag2` metadata record (`serialized_metadata`, `ROS_DISTRO`).
//!
//! A file its writer did not close (the recorder killed, the power cut) ends without its
//! summary and footer, maybe inside a chunk: [`read`] gives every message before the cut
//! (in a compressed chunk, none of that chunk) and says what it left, and [`rewrite`] makes
//! such a file whole again.

use super::{BagError, BagMessage, FileContents, OfferedQos, TopicInfo};
use mcap::records::{MessageHeader, Metadata};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The largest chunk, uncompressed [bytes]; [`McapFile::flush`] ends one sooner.
pub const CHUNK_SIZE: u64 = 1 << 20;

/// Writes one `.mcap` file.
pub struct McapFile {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// The same file, to sync what a flush wrote.
    sync: File,
    channels: HashMap<usize, u16>,
    schemas: HashMap<String, u16>,
    bytes: u64,
}

impl McapFile {
    pub fn create(path: &Path, zstd: bool) -> Result<Self, BagError> {
        let file =
            File::create(path).map_err(|e| BagError::io(path, format!("cannot create: {e}")))?;
        let sync = file.try_clone().map_err(|e| BagError::io(path, e))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("pe_hybrid ", env!("CARGO_PKG_VERSION")))
            .compression(zstd.then_some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_SIZE));
        let writer = options
            .create(BufWriter::with_capacity(1 << 16, file))
            .map_err(|e| BagError::io_chain(path, &e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            sync,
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

    /// Ends the chunk being written and syncs the file to its disk: a process killed, or a
    /// machine that loses power, after this loses nothing written before it.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.writer
            .flush()
            .map_err(|e| BagError::io_chain(&self.path, &e))?;
        self.sync
            .sync_data()
            .map_err(|e| BagError::io(&self.path, e))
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

/// The topics and messages of one `.mcap` file. A file that stops early (its writer was
/// killed) gives the messages before the cut (of a compressed chunk cut short, none), with
/// [`FileContents::damage`] saying so; a file that is not MCAP, or whose messages are not CDR, is an error.
pub fn read(path: &Path) -> Result<FileContents, BagError> {
    let bytes = std::fs::read(path).map_err(|e| BagError::io(path, format!("cannot read: {e}")))?;
    read_bytes(path, &bytes)
}

/// [`read`] of a file's `bytes` (`path` names it in errors).
pub fn read_bytes(path: &Path, bytes: &[u8]) -> Result<FileContents, BagError> {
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
    let closed = mcap::read::footer(bytes).is_ok();
    if closed {
        if let Ok(Some(summary)) = mcap::Summary::read(bytes) {
            let mut ids: Vec<_> = summary.channels.keys().copied().collect();
            ids.sort();
            for id in ids {
                add(&summary.channels[&id], &mut topics);
            }
        }
    }
    let zstd = chunks_are_zstd(bytes);
    let options = mcap::read::Options::ValidateChunkCrcs.into();
    let stream = mcap::MessageStream::new_with_options(bytes, options)
        .map_err(|e| BagError::corrupt(path, e))?;
    let mut damage = None;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                damage = Some(format!(
                    "{}: the file stops after {} messages ({e}): {}; the messages up to \
                     the cut are read (`pe_bag reindex` makes it whole)",
                    path.display(),
                    messages.len(),
                    if closed {
                        "damaged"
                    } else {
                        "its writer did not close it"
                    }
                ));
                break;
            }
        };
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
    if damage.is_none() && !closed {
        damage = Some(format!(
            "{}: the file ends without its MCAP footer after {} messages (its writer did not \
             close it; `pe_bag reindex` makes it whole)",
            path.display(),
            messages.len()
        ));
    }
    messages.sort_by_key(|m| m.log_time);
    Ok(FileContents {
        topics,
        messages,
        zstd,
        damage,
    })
}

/// Whether the first chunk of the file is zstd-compressed.
fn chunks_are_zstd(bytes: &[u8]) -> bool {
    let Ok(reader) = mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    ) else {
        return false;
    };
    for record in reader {
        match record {
            Ok(mcap::records::Record::Chunk { header, .. }) => return header.compression == "zstd",
            Ok(_) => {}
            Err(_) => return false,
        }
    }
    false
}

/// Writes `contents` to `path` as a whole, closed file with the bag's `metadata_yaml` in it
/// (through a temporary file beside it, renamed over `path` once complete).
pub fn rewrite(
    path: &Path,
    contents: &FileContents,
    metadata_yaml: &str,
    ros_distro: &str,
) -> Result<(), BagError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".reindexing");
    let tmp = PathBuf::from(tmp);
    let _ = std::fs::remove_file(&tmp);
    let mut f = McapFile::create(&tmp, contents.zstd)?;
    for (i, t) in contents.topics.iter().enumerate() {
        f.add_topic(i, t)?;
    }
    let mut sequences = vec![0u32; contents.topics.len()];
    for m in &contents.messages {
        f.write(m, sequences[m.topic])?;
        sequences[m.topic] = sequences[m.topic].wrapping_add(1);
    }
    f.finish(metadata_yaml, ros_distro)?;
    std::fs::rename(&tmp, path).map_err(|e| BagError::io(path, e))
}

fn topic_of(c: &mcap::Channel<'_>) -> TopicInfo {
    let schema = c.schema.as_ref();
    TopicInfo {
        name: c.topic.clone(),
        type_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
        offered_qos: c
            .metadata
            .get("offered_qos_profiles")
            .map(|s| OfferedQos::list_from_yaml(&yaml_serde::Value::String(s.clone())))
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
