//! Reading a bag: a rosbag2 directory (its `metadata.yaml` names the storage and the files;
//! without one, the `.mcap` or `.db3` files in it), or one storage file. Written by us,
//! by `ros2 bag` or by `rosbags`.

use super::metadata::MetadataFile;
use super::{
    mcap_file, sqlite_file, BagError, BagMessage, FileContents, OfferedQos, Storage, TopicInfo,
};
use std::path::{Path, PathBuf};

pub struct BagReader {
    /// The bag directory (or the file given).
    pub path: PathBuf,
    pub metadata: Option<MetadataFile>,
    pub storage: Storage,
    pub files: Vec<PathBuf>,
    /// Every topic of the bag, in the order first seen.
    pub topics: Vec<TopicInfo>,
    /// What [`Self::for_each`] found wrong and left out, one line a file (a file its
    /// recorder did not close): the messages before it are read.
    pub damage: Vec<String>,
}

fn storage_of(path: &Path) -> Option<Storage> {
    match path.extension()?.to_str()? {
        "mcap" => Some(Storage::Mcap),
        "db3" => Some(Storage::Sqlite3),
        _ => None,
    }
}

impl BagReader {
    pub fn open(path: &Path) -> Result<Self, BagError> {
        if !path.exists() {
            return Err(BagError::io(
                path,
                "no such bag (directory or .mcap/.db3 file)",
            ));
        }
        if path.is_file() {
            let storage = storage_of(path).ok_or_else(|| {
                BagError::corrupt(path, "neither a bag directory nor a .mcap or .db3 file")
            })?;
            return Ok(Self {
                path: path.into(),
                metadata: None,
                storage,
                files: vec![path.into()],
                topics: vec![],
                damage: vec![],
            });
        }
        let meta_path = path.join("metadata.yaml");
        let (metadata, storage, files) = if meta_path.is_file() {
            let text =
                std::fs::read_to_string(&meta_path).map_err(|e| BagError::io(&meta_path, e))?;
            let m = MetadataFile::from_yaml(&text).map_err(|e| BagError::corrupt(&meta_path, e))?;
            let info = &m.rosbag2_bagfile_information;
            let storage = Storage::parse(&info.storage_identifier)
                .map_err(|e| BagError::corrupt(&meta_path, e))?;
            if !info.compression_format.is_empty() {
                return Err(BagError::corrupt(
                    &meta_path,
                    format!("file compression `{}` is not supported (record with storage-level compression instead)", info.compression_format),
                ));
            }
            let files: Vec<PathBuf> = info
                .relative_file_paths
                .iter()
                .map(|f| path.join(f))
                .collect();
            if let Some(missing) = files.iter().find(|f| !f.is_file()) {
                return Err(BagError::corrupt(
                    &meta_path,
                    format!("lists {}, which is missing", missing.display()),
                ));
            }
            (Some(m), storage, files)
        } else {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| BagError::io(path, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| storage_of(p).is_some())
                .collect();
            files.sort();
            let storage = files.first().and_then(|f| storage_of(f)).ok_or_else(|| {
                BagError::corrupt(path, "no metadata.yaml and no .mcap or .db3 file")
            })?;
            (None, storage, files)
        };
        let topics = metadata
            .as_ref()
            .map(|m| {
                m.rosbag2_bagfile_information
                    .topics_with_message_count
                    .iter()
                    .map(|t| TopicInfo {
                        name: t.topic_metadata.name.clone(),
                        type_name: t.topic_metadata.type_name.clone(),
                        offered_qos: OfferedQos::list_from_yaml(
                            &t.topic_metadata.offered_qos_profiles,
                        ),
                        type_hash: t.topic_metadata.type_description_hash.clone(),
                        definition: String::new(),
                    })
                    .collect()
            })
            .unwrap_or_default();
        Ok(Self {
            path: path.into(),
            metadata,
            storage,
            files,
            topics,
            damage: vec![],
        })
    }

    fn topic_index(&mut self, t: TopicInfo) -> usize {
        match self
            .topics
            .iter()
            .position(|x| x.name == t.name && x.type_name == t.type_name)
        {
            Some(i) => {
                let known = &mut self.topics[i];
                if known.definition.is_empty() {
                    known.definition = t.definition;
                }
                if known.type_hash.is_empty() {
                    known.type_hash = t.type_hash;
                }
                if known.offered_qos.is_empty() {
                    known.offered_qos = t.offered_qos;
                }
                i
            }
            None => {
                self.topics.push(t);
                self.topics.len() - 1
            }
        }
    }

    /// Calls `f` with every message, file by file, each file in log-time order; `topic`
    /// indexes [`Self::topics`]. Returns the number of messages.
    pub fn for_each(
        &mut self,
        mut f: impl FnMut(&[TopicInfo], BagMessage),
    ) -> Result<u64, BagError> {
        let mut n = 0;
        self.damage.clear();
        for file in self.files.clone() {
            let contents = self.read_file(&file)?;
            self.damage.extend(contents.damage);
            let map: Vec<usize> = contents
                .topics
                .into_iter()
                .map(|t| self.topic_index(t))
                .collect();
            for mut m in contents.messages {
                m.topic = map[m.topic];
                n += 1;
                f(&self.topics, m);
            }
        }
        if let Some(meta) = &self.metadata {
            let expected = meta.rosbag2_bagfile_information.message_count;
            if n < expected {
                // Name what each file's reader found amiss (a file that stops early, one never
                // closed): the bag directory alone does not say which file is short.
                let cut = if self.damage.is_empty() {
                    String::new()
                } else {
                    format!(": {}", self.damage.join("; "))
                };
                return Err(BagError::corrupt(
                    &self.path,
                    format!(
                        "metadata.yaml counts {expected} messages, the files hold {n} (truncated?){cut}"
                    ),
                ));
            }
        }
        Ok(n)
    }

    /// One storage file of the bag, read whole.
    pub fn read_file(&self, file: &Path) -> Result<FileContents, BagError> {
        match self.storage {
            Storage::Mcap => mcap_file::read(file),
            Storage::Sqlite3 => sqlite_file::read(file),
        }
    }

    /// Every message, in log-time order.
    pub fn read_all(&mut self) -> Result<Vec<BagMessage>, BagError> {
        let mut all = Vec::new();
        self.for_each(|_, m| all.push(m))?;
        all.sort_by_key(|m| m.log_time);
        Ok(all)
    }
}
