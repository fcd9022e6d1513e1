//! `pe_bag reindex`: a bag whose recorder was killed (or lost power) made whole again. As
//! `ros2 bag reindex` does, `metadata.yaml` is written anew from what the storage files
//! hold; and each file its writer did not close is repaired: an MCAP file that stops early
//! is rewritten with the messages of its complete chunks, its summary and its footer, a
//! sqlite3 file has its write-ahead log folded in. Whole files are left as they are.

use super::metadata::MetadataFile;
use super::writer::{default_distro, describe, write_metadata_file, FileStats};
use super::{mcap_file, sqlite_file, BagError, FileContents, Storage, TopicInfo};
use std::path::{Path, PathBuf};

/// One storage file of a reindexed bag.
#[derive(Debug, Clone, PartialEq)]
pub struct ReindexedFile {
    pub path: PathBuf,
    pub messages: u64,
    /// What was wrong with it and is now repaired; `None`: it was whole.
    pub repaired: Option<String>,
}

/// What [`reindex`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Reindexed {
    pub files: Vec<ReindexedFile>,
    /// The `metadata.yaml` written.
    pub metadata: MetadataFile,
}

/// The storage files in `dir`, in the order written (`<name>_<n>.<ext>` by `n`).
fn storage_files(dir: &Path) -> Result<(Storage, Vec<PathBuf>), BagError> {
    let mut files: Vec<(u64, PathBuf)> = Vec::new();
    let mut storage = None;
    let entries = std::fs::read_dir(dir).map_err(|e| BagError::io(dir, e))?;
    for entry in entries {
        let path = entry.map_err(|e| BagError::io(dir, e))?.path();
        let kind = match path.extension().and_then(|e| e.to_str()) {
            Some("mcap") => Storage::Mcap,
            Some("db3") => Storage::Sqlite3,
            _ => continue,
        };
        if storage.is_some_and(|s| s != kind) {
            return Err(BagError::corrupt(
                dir,
                "holds both .mcap and .db3 files: not one bag",
            ));
        }
        storage = Some(kind);
        let index = path
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.rsplit('_').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or(u64::MAX);
        files.push((index, path));
    }
    files.sort();
    let storage =
        storage.ok_or_else(|| BagError::corrupt(dir, "no .mcap or .db3 file to reindex"))?;
    Ok((storage, files.into_iter().map(|(_, p)| p).collect()))
}

fn read(storage: Storage, file: &Path) -> Result<FileContents, BagError> {
    match storage {
        Storage::Mcap => mcap_file::read(file),
        Storage::Sqlite3 => sqlite_file::read(file),
    }
}

/// Reindexes the bag directory `dir`: repairs its unclosed files and writes its
/// `metadata.yaml` from what they hold.
pub fn reindex(dir: &Path) -> Result<Reindexed, BagError> {
    if !dir.is_dir() {
        return Err(BagError::Usage(format!(
            "{}: reindex takes a bag directory",
            dir.display()
        )));
    }
    let (storage, paths) = storage_files(dir)?;
    // The distribution the recorder named, when its metadata.yaml still reads.
    let ros_distro = std::fs::read_to_string(dir.join("metadata.yaml"))
        .ok()
        .and_then(|t| MetadataFile::from_yaml(&t).ok())
        .map(|m| m.rosbag2_bagfile_information.ros_distro)
        .filter(|d| !d.is_empty())
        .unwrap_or_else(default_distro);
    let mut topics: Vec<TopicInfo> = Vec::new();
    let mut counts: Vec<u64> = Vec::new();
    let mut stats = Vec::new();
    let mut files = Vec::new();
    for path in &paths {
        let contents = read(storage, path)?;
        for m in &contents.messages {
            let t = &contents.topics[m.topic];
            let i = match topics
                .iter()
                .position(|x| x.name == t.name && x.type_name == t.type_name)
            {
                Some(i) => i,
                None => {
                    topics.push(t.clone());
                    counts.push(0);
                    topics.len() - 1
                }
            };
            counts[i] += 1;
        }
        // Topics without messages are kept too.
        for t in &contents.topics {
            if !topics
                .iter()
                .any(|x| x.name == t.name && x.type_name == t.type_name)
            {
                topics.push(t.clone());
                counts.push(0);
            }
        }
        let first = contents.messages.iter().map(|m| m.log_time).min();
        let last = contents.messages.iter().map(|m| m.log_time).max();
        stats.push(FileStats {
            path: path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            first: first.unwrap_or(0),
            last: last.unwrap_or(0),
            count: contents.messages.len() as u64,
        });
        files.push(ReindexedFile {
            path: path.clone(),
            messages: contents.messages.len() as u64,
            repaired: contents.damage,
        });
    }
    let metadata = describe(storage, &ros_distro, &topics, &counts, &stats);
    let yaml = metadata.to_yaml();
    for f in files.iter().filter(|f| f.repaired.is_some()) {
        match storage {
            Storage::Mcap => {
                mcap_file::rewrite(&f.path, &read(storage, &f.path)?, &yaml, &ros_distro)?
            }
            Storage::Sqlite3 => sqlite_file::fold_log(&f.path)?,
        }
    }
    write_metadata_file(dir, &metadata)?;
    Ok(Reindexed { files, metadata })
}
