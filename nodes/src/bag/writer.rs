//! A whole bag: the directory, its storage files (`<dir>_0.mcap`, `<dir>_1.mcap`, ... when
//! split by size or duration) and `metadata.yaml`, rewritten at every split and on close so
//! a bag cut short by a crash still describes the files it finished.

use super::mcap_file::McapFile;
use super::metadata::{
    BagMetadata, FileMetadata, MetadataFile, Nanoseconds, SinceEpoch, TopicMetadata,
    TopicWithCount, VERSION,
};
use super::sqlite_file::SqliteFile;
use super::{BagError, BagMessage, OfferedQos, Storage, TopicInfo};
use std::path::{Path, PathBuf};

/// How to write a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagOptions {
    pub storage: Storage,
    /// zstd chunk compression (MCAP only).
    pub zstd: bool,
    /// Start a new file after this many bytes of messages (0: never).
    pub max_bag_size: u64,
    /// Start a new file after this many seconds of log time (0: never).
    pub max_bag_duration: f64,
    pub ros_distro: String,
}

impl Default for BagOptions {
    fn default() -> Self {
        Self {
            storage: Storage::Mcap,
            zstd: false,
            max_bag_size: 0,
            max_bag_duration: 0.0,
            ros_distro: default_distro(),
        }
    }
}

/// `$ROS_DISTRO`, else the distribution ros2-client is built for.
pub fn default_distro() -> String {
    std::env::var("ROS_DISTRO")
        .ok()
        .filter(|d| !d.is_empty())
        .unwrap_or_else(|| "jazzy".into())
}

enum Open {
    Mcap(Box<McapFile>),
    Sqlite(SqliteFile),
}

impl Open {
    fn bytes(&self) -> u64 {
        match self {
            Open::Mcap(f) => f.bytes(),
            Open::Sqlite(f) => f.bytes(),
        }
    }
}

/// One storage file of a bag as its metadata describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct FileStats {
    /// Relative to the bag directory.
    pub path: String,
    /// Log times of its first and last message [ns since the epoch].
    pub first: u64,
    pub last: u64,
    pub count: u64,
}

/// Writes a bag; call [`BagWriter::close`] (dropping it closes too, reporting errors to
/// stderr).
pub struct BagWriter {
    dir: PathBuf,
    options: BagOptions,
    topics: Vec<TopicInfo>,
    counts: Vec<u64>,
    sequences: Vec<u32>,
    current: Option<Open>,
    files: Vec<FileStats>,
    closed: bool,
}

impl BagWriter {
    /// Creates the bag directory `dir` (which must not exist yet, as with `ros2 bag record`)
    /// and its first file.
    pub fn create(dir: &Path, options: BagOptions) -> Result<Self, BagError> {
        if options.zstd && options.storage == Storage::Sqlite3 {
            return Err(BagError::Usage(
                "zstd compression needs mcap storage (sqlite3 has no chunk compression)".into(),
            ));
        }
        if !(options.max_bag_duration.is_finite() && options.max_bag_duration >= 0.0) {
            return Err(BagError::Usage(format!(
                "max_bag_duration {} must be >= 0",
                options.max_bag_duration
            )));
        }
        if dir.exists() {
            return Err(BagError::io(
                dir,
                "the bag directory already exists: give a new `output`",
            ));
        }
        if dir.file_name().is_none() {
            return Err(BagError::io(dir, "not a directory name"));
        }
        std::fs::create_dir_all(dir)
            .map_err(|e| BagError::io(dir, format!("cannot create the bag directory: {e}")))?;
        let mut w = Self {
            dir: dir.to_path_buf(),
            options,
            topics: vec![],
            counts: vec![],
            sequences: vec![],
            current: None,
            files: vec![],
            closed: false,
        };
        w.open_next()?;
        w.write_metadata_file()?;
        Ok(w)
    }

    fn base(&self) -> String {
        self.dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    fn open_next(&mut self) -> Result<(), BagError> {
        let name = format!(
            "{}_{}.{}",
            self.base(),
            self.files.len(),
            self.options.storage.extension()
        );
        let path = self.dir.join(&name);
        let mut open = match self.options.storage {
            Storage::Mcap => Open::Mcap(Box::new(McapFile::create(&path, self.options.zstd)?)),
            Storage::Sqlite3 => Open::Sqlite(SqliteFile::create(&path, &self.options.ros_distro)?),
        };
        for (i, t) in self.topics.iter().enumerate() {
            match &mut open {
                Open::Mcap(f) => f.add_topic(i, t)?,
                Open::Sqlite(f) => f.add_topic(i, t)?,
            }
        }
        self.current = Some(open);
        self.files.push(FileStats {
            path: name,
            first: 0,
            last: 0,
            count: 0,
        });
        Ok(())
    }

    /// Adds a topic; returns its index for [`Self::write`].
    pub fn add_topic(&mut self, t: TopicInfo) -> Result<usize, BagError> {
        let i = self.topics.len();
        match self.current.as_mut().expect("open while not closed") {
            Open::Mcap(f) => f.add_topic(i, &t)?,
            Open::Sqlite(f) => f.add_topic(i, &t)?,
        }
        self.topics.push(t);
        self.counts.push(0);
        self.sequences.push(0);
        Ok(i)
    }

    /// Writes one message (its `topic` an index from [`Self::add_topic`]), splitting first if
    /// the current file is full.
    pub fn write(&mut self, m: &BagMessage) -> Result<(), BagError> {
        if m.topic >= self.topics.len() {
            return Err(BagError::Usage(format!(
                "topic index {} was not added",
                m.topic
            )));
        }
        let f = self.files.last().expect("a file is open");
        let by_size = self.options.max_bag_size > 0
            && self
                .current
                .as_ref()
                .is_some_and(|c| c.bytes() >= self.options.max_bag_size);
        let by_time = self.options.max_bag_duration > 0.0
            && f.count > 0
            && m.log_time.saturating_sub(f.first) as f64 >= self.options.max_bag_duration * 1e9;
        if (by_size || by_time) && f.count > 0 {
            self.finish_current()?;
            self.open_next()?;
            self.write_metadata_file()?;
        }
        let seq = self.sequences[m.topic];
        self.sequences[m.topic] = seq.wrapping_add(1);
        match self.current.as_mut().expect("open while not closed") {
            Open::Mcap(f) => f.write(m, seq)?,
            Open::Sqlite(f) => f.write(m)?,
        }
        self.counts[m.topic] += 1;
        let f = self.files.last_mut().expect("a file is open");
        if f.count == 0 || m.log_time < f.first {
            f.first = m.log_time;
        }
        f.last = f.last.max(m.log_time);
        f.count += 1;
        Ok(())
    }

    fn finish_current(&mut self) -> Result<(), BagError> {
        let yaml = self.metadata().to_yaml();
        match self.current.take() {
            Some(Open::Mcap(f)) => f.finish(&yaml, &self.options.ros_distro),
            Some(Open::Sqlite(f)) => f.finish(&yaml),
            None => Ok(()),
        }
    }

    /// Ends the current chunk (MCAP) or transaction (sqlite3), so that a recorder killed
    /// after this loses nothing written before it.
    pub fn flush(&mut self) -> Result<(), BagError> {
        match self.current.as_mut() {
            Some(Open::Mcap(f)) => f.flush(),
            Some(Open::Sqlite(f)) => f.flush(),
            None => Ok(()),
        }
    }

    /// The metadata of what is written so far.
    pub fn metadata(&self) -> MetadataFile {
        describe(
            self.options.storage,
            &self.options.ros_distro,
            &self.topics,
            &self.counts,
            &self.files,
        )
    }

    fn write_metadata_file(&self) -> Result<(), BagError> {
        write_metadata_file(&self.dir, &self.metadata())
    }

    /// Finishes the last file and writes `metadata.yaml`; returns the final metadata.
    pub fn close(mut self) -> Result<MetadataFile, BagError> {
        self.close_inner()
    }

    fn close_inner(&mut self) -> Result<MetadataFile, BagError> {
        self.closed = true;
        self.finish_current()?;
        self.write_metadata_file()?;
        Ok(self.metadata())
    }
}

/// The metadata of a bag of `files` holding `topics`, `counts[i]` messages of topic `i`.
pub fn describe(
    storage: Storage,
    ros_distro: &str,
    topics: &[TopicInfo],
    counts: &[u64],
    files: &[FileStats],
) -> MetadataFile {
    let written: Vec<&FileStats> = files.iter().filter(|f| f.count > 0).collect();
    let first = written.iter().map(|f| f.first).min().unwrap_or(0);
    let last = written.iter().map(|f| f.last).max().unwrap_or(0);
    let files: Vec<FileMetadata> = files
        .iter()
        .map(|f| FileMetadata {
            path: f.path.clone(),
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: f.first,
            },
            duration: Nanoseconds {
                nanoseconds: f.last - f.first,
            },
            message_count: f.count,
        })
        .collect();
    MetadataFile {
        rosbag2_bagfile_information: BagMetadata {
            version: VERSION,
            storage_identifier: storage.identifier().into(),
            duration: Nanoseconds {
                nanoseconds: last - first,
            },
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: first,
            },
            message_count: counts.iter().sum(),
            topics_with_message_count: topics
                .iter()
                .zip(counts)
                .map(|(t, &c)| TopicWithCount {
                    topic_metadata: TopicMetadata {
                        name: t.name.clone(),
                        type_name: t.type_name.clone(),
                        serialization_format: "cdr".into(),
                        offered_qos_profiles: yaml_serde::Value::Sequence(
                            t.offered_qos.iter().map(OfferedQos::to_yaml).collect(),
                        ),
                        type_description_hash: t.type_hash.clone(),
                    },
                    message_count: c,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: files.iter().map(|f| f.path.clone()).collect(),
            files,
            custom_data: None,
            ros_distro: ros_distro.to_string(),
        },
    }
}

/// Writes `metadata` as `dir/metadata.yaml` (through a temporary file, renamed over it).
pub fn write_metadata_file(dir: &Path, metadata: &MetadataFile) -> Result<(), BagError> {
    let path = dir.join("metadata.yaml");
    let tmp = dir.join(".metadata.yaml.tmp");
    std::fs::write(&tmp, metadata.to_yaml()).map_err(|e| BagError::io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| BagError::io(&path, e))
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if !self.closed {
            if let Err(e) = self.close_inner() {
                eprintln!("error: closing bag {}: {e}", self.dir.display());
            }
        }
    }
}
