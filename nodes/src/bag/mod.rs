//! rosbag2 bags without ROS 2: the standard directory layout (`metadata.yaml` plus
//! `<dir>_<n>.mcap` or `.db3` files), written and read here. DDS-free; the `recorder` node
//! and the `pe_bag` tool put it on the wire.
//!
//! - [`msgdefs`], [`typehash`]: the embedded message definitions and RIHS01 hashes;
//! - [`metadata`]: `metadata.yaml`, version 9;
//! - [`mcap_file`], [`sqlite_file`]: one storage file of each kind;
//! - [`writer`], [`reader`]: a whole bag (splitting, metadata, several files);
//! - [`reindex`]: a bag whose recorder was killed made whole again;
//! - [`codec`]: the suite's message types as CDR bytes.

pub mod codec;
pub mod mcap_file;
pub mod metadata;
pub mod msgdefs;
pub mod reader;
pub mod reindex;
pub mod sqlite_file;
pub mod typehash;
pub mod writer;

pub use metadata::OfferedQos;
pub use reader::BagReader;
pub use writer::{BagOptions, BagWriter};

use std::path::{Path, PathBuf};

/// A bag problem, naming the file (and what was wrong with it).
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{path}: not a readable bag: {message}")]
    Corrupt { path: PathBuf, message: String },
    #[error("{0}")]
    Usage(String),
}

impl BagError {
    pub fn io(path: &Path, e: impl std::fmt::Display) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
    pub fn corrupt(path: &Path, e: impl std::fmt::Display) -> Self {
        Self::Corrupt {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
    /// An I/O failure from a library error, with its causes (`... : No space left on device`).
    pub fn io_chain(path: &Path, e: &(dyn std::error::Error + 'static)) -> Self {
        Self::io(path, chain(e))
    }
}

/// An error and its sources, `outer: inner: ...`.
pub fn chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let text = s.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        source = s.source();
    }
    out
}

/// The storage plugin of a bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Storage {
    Mcap,
    Sqlite3,
}

impl Storage {
    /// By rosbag2's storage identifier: `mcap` or `sqlite3`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "mcap" => Ok(Self::Mcap),
            "sqlite3" => Ok(Self::Sqlite3),
            other => Err(format!(
                "storage `{other}` is unknown: use \"mcap\" or \"sqlite3\""
            )),
        }
    }
    pub fn identifier(self) -> &'static str {
        match self {
            Self::Mcap => "mcap",
            Self::Sqlite3 => "sqlite3",
        }
    }
    pub fn extension(self) -> &'static str {
        match self {
            Self::Mcap => "mcap",
            Self::Sqlite3 => "db3",
        }
    }
}

/// One recorded topic.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Absolute topic name.
    pub name: String,
    /// `pkg/msg/Name`.
    pub type_name: String,
    pub offered_qos: Vec<OfferedQos>,
    /// RIHS01 hash, empty if not known.
    pub type_hash: String,
    /// The complete `ros2msg` definition, empty if not known.
    pub definition: String,
}

impl TopicInfo {
    /// A topic of a type [`msgdefs`] knows: its definition and hash filled in.
    pub fn known(
        name: &str,
        type_name: &str,
        offered_qos: Vec<OfferedQos>,
    ) -> Result<Self, String> {
        Ok(Self {
            name: name.to_string(),
            type_name: type_name.to_string(),
            offered_qos,
            type_hash: typehash::rihs01(type_name)?,
            definition: msgdefs::complete_definition(type_name)?,
        })
    }
}

/// One message of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    /// Index into the reader's topics.
    pub topic: usize,
    /// Receive time [ns since the epoch].
    pub log_time: u64,
    /// The message's own stamp [ns] (MCAP only; the log time for sqlite3).
    pub publish_time: u64,
    /// CDR, with its 4-byte encapsulation header.
    pub data: Vec<u8>,
}

/// What one storage file holds.
#[derive(Debug, Default)]
pub struct FileContents {
    pub topics: Vec<TopicInfo>,
    /// In log-time order.
    pub messages: Vec<BagMessage>,
    /// Whether its chunks are zstd-compressed.
    pub zstd: bool,
    /// What was wrong with the file and left out (a file its writer did not close ends
    /// without its footer, maybe inside a chunk); `None` when it is whole.
    pub damage: Option<String>,
}
