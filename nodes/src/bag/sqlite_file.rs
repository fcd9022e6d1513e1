//! One sqlite3 file as rosbag2's `sqlite3` storage plugin writes it (schema version 4: the
//! `topics` table with type hashes, `message_definitions`, `messages`, and the bag metadata in
//! `metadata`). Messages go in batched transactions (and one at least every
//! [`SqliteFile::flush`]) into a write-ahead log, as rosbag2's `resilient` storage preset
//! has it: a writer killed mid-transaction loses that transaction only, and the file stays
//! whole. On `finish` the log is folded back in, leaving one `.db3` file.

use super::{BagError, BagMessage, FileContents, OfferedQos, TopicInfo};
use rusqlite::{params, Connection, OpenFlags};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

const SCHEMA: &str = "
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
  encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
";

/// Messages per transaction.
const BATCH: usize = 2000;

/// Writes one `.db3` file.
pub struct SqliteFile {
    path: PathBuf,
    conn: Connection,
    pending: usize,
    types: BTreeSet<String>,
    bytes: u64,
}

impl SqliteFile {
    pub fn create(path: &Path, ros_distro: &str) -> Result<Self, BagError> {
        if path.exists() {
            return Err(BagError::io(path, "already exists"));
        }
        let err = |e: rusqlite::Error| BagError::io(path, e);
        let conn = Connection::open(path)
            .map_err(|e| BagError::io(path, format!("cannot create: {e}")))?;
        // Write-ahead log, synced at every commit (once a second, `flush`): a power cut loses
        // at most the transaction in progress, and leaves the database whole.
        conn.execute_batch("PRAGMA journal_mode=WAL; PRAGMA synchronous=FULL;")
            .map_err(err)?;
        conn.execute_batch(SCHEMA).map_err(err)?;
        conn.execute(
            "INSERT INTO schema(schema_version, ros_distro) VALUES (4, ?1)",
            params![ros_distro],
        )
        .map_err(err)?;
        conn.execute_batch("BEGIN").map_err(err)?;
        Ok(Self {
            path: path.to_path_buf(),
            conn,
            pending: 0,
            types: BTreeSet::new(),
            bytes: 0,
        })
    }

    pub fn add_topic(&mut self, index: usize, t: &TopicInfo) -> Result<(), BagError> {
        let err = |e: rusqlite::Error| BagError::io(&self.path, e);
        if self.types.insert(t.type_name.clone()) {
            self.conn
                .execute(
                    "INSERT INTO message_definitions(topic_type, encoding, encoded_message_definition, type_description_hash) VALUES (?1, 'ros2msg', ?2, ?3)",
                    params![t.type_name, t.definition, t.type_hash],
                )
                .map_err(err)?;
        }
        self.conn
            .execute(
                "INSERT INTO topics(id, name, type, serialization_format, offered_qos_profiles, type_description_hash) VALUES (?1, ?2, ?3, 'cdr', ?4, ?5)",
                params![index as i64 + 1, t.name, t.type_name, OfferedQos::list_to_yaml_text(&t.offered_qos), t.type_hash],
            )
            .map_err(err)?;
        Ok(())
    }

    pub fn write(&mut self, m: &BagMessage) -> Result<(), BagError> {
        let err = |e: rusqlite::Error| BagError::io(&self.path, e);
        let mut stmt = self
            .conn
            .prepare_cached("INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)")
            .map_err(err)?;
        stmt.execute(params![m.topic as i64 + 1, m.log_time as i64, m.data])
            .map_err(err)?;
        drop(stmt);
        self.bytes += m.data.len() as u64 + 24;
        self.pending += 1;
        if self.pending >= BATCH {
            self.conn.execute_batch("COMMIT; BEGIN").map_err(err)?;
            self.pending = 0;
        }
        Ok(())
    }

    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Commits the messages written since the last commit, syncing the log: a process
    /// killed, or a machine that loses power, after this loses none of them.
    pub fn flush(&mut self) -> Result<(), BagError> {
        if self.pending > 0 {
            self.conn
                .execute_batch("COMMIT; BEGIN")
                .map_err(|e| BagError::io(&self.path, e))?;
            self.pending = 0;
        }
        Ok(())
    }

    /// Stores the bag metadata and commits.
    pub fn finish(self, metadata_yaml: &str) -> Result<(), BagError> {
        let err = |e: rusqlite::Error| BagError::io(&self.path, e);
        self.conn
            .execute(
                "INSERT INTO metadata(metadata_version, metadata) VALUES (?1, ?2)",
                params![super::metadata::VERSION, metadata_yaml],
            )
            .map_err(err)?;
        self.conn.execute_batch("COMMIT").map_err(err)?;
        // One file again: the log folded back, as other readers expect a closed bag.
        self.conn
            .execute_batch("PRAGMA journal_mode=DELETE")
            .map_err(err)?;
        self.conn
            .close()
            .map_err(|(_, e)| BagError::io(&self.path, e))
    }
}

/// The topics and messages of one `.db3` file, messages in timestamp order.
/// The write-ahead log beside `path`, which only a file its writer did not close has.
fn wal_of(path: &Path) -> PathBuf {
    let mut wal = path.as_os_str().to_owned();
    wal.push("-wal");
    PathBuf::from(wal)
}

/// The topics and messages of one `.db3` file. One its writer did not close (a write-ahead
/// log beside it) gives the messages of the transactions it committed, with
/// [`FileContents::damage`] saying so.
pub fn read(path: &Path) -> Result<FileContents, BagError> {
    if !path.is_file() {
        return Err(BagError::io(path, "no such file"));
    }
    let bad = |e: rusqlite::Error| {
        BagError::corrupt(path, format!("{e} (truncated or damaged sqlite3 file?)"))
    };
    // Reading a log a killed writer left needs write access (sqlite rebuilds its index);
    // the messages are not changed.
    let unclosed = wal_of(path).is_file();
    let flags = if unclosed {
        OpenFlags::SQLITE_OPEN_READ_WRITE
    } else {
        OpenFlags::SQLITE_OPEN_READ_ONLY
    };
    let conn = Connection::open_with_flags(path, flags).map_err(bad)?;
    let check: String = conn
        .query_row("PRAGMA quick_check", [], |r| r.get(0))
        .map_err(bad)?;
    if check != "ok" {
        return Err(BagError::corrupt(
            path,
            format!("sqlite3 integrity check: {check}"),
        ));
    }
    let has_defs: bool = conn
        .query_row(
            "SELECT count(*) FROM sqlite_master WHERE name = 'message_definitions'",
            [],
            |r| r.get::<_, i64>(0),
        )
        .map_err(bad)?
        > 0;
    let has_hash: bool = conn
        .query_row(
            "SELECT count(*) FROM pragma_table_info('topics') WHERE name = 'type_description_hash'",
            [],
            |r| r.get::<_, i64>(0),
        )
        .map_err(bad)?
        > 0;
    let mut defs = std::collections::HashMap::new();
    if has_defs {
        let mut q = conn
            .prepare("SELECT topic_type, encoded_message_definition FROM message_definitions")
            .map_err(bad)?;
        let rows = q
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?)))
            .map_err(bad)?;
        for row in rows {
            let (t, d) = row.map_err(bad)?;
            defs.insert(t, d);
        }
    }
    let sql = if has_hash {
        "SELECT id, name, type, offered_qos_profiles, type_description_hash FROM topics ORDER BY id"
    } else {
        "SELECT id, name, type, offered_qos_profiles, '' FROM topics ORDER BY id"
    };
    let mut q = conn.prepare(sql).map_err(bad)?;
    let mut ids = Vec::new();
    let mut topics = Vec::new();
    let rows = q
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, String>(3)?,
                r.get::<_, String>(4)?,
            ))
        })
        .map_err(bad)?;
    for row in rows {
        let (id, name, ty, qos, hash) = row.map_err(bad)?;
        ids.push(id);
        topics.push(TopicInfo {
            name,
            definition: defs.get(&ty).cloned().unwrap_or_default(),
            type_name: ty,
            offered_qos: OfferedQos::list_from_yaml(&yaml_serde::Value::String(qos)),
            type_hash: hash,
        });
    }
    let mut q = conn
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id")
        .map_err(bad)?;
    let rows = q
        .query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, Vec<u8>>(2)?,
            ))
        })
        .map_err(bad)?;
    let mut messages = Vec::new();
    for row in rows {
        let (tid, ts, data) = row.map_err(bad)?;
        let topic = ids.iter().position(|&i| i == tid).ok_or_else(|| {
            BagError::corrupt(
                path,
                format!("a message names topic id {tid}, which is not in `topics`"),
            )
        })?;
        messages.push(BagMessage {
            topic,
            log_time: ts as u64,
            publish_time: ts as u64,
            data,
        });
    }
    let damage = unclosed.then(|| {
        format!(
            "{}: its writer did not close it (a write-ahead log is beside it): the {} messages \
             of its committed transactions are read (`pe_bag reindex` folds the log in)",
            path.display(),
            messages.len()
        )
    });
    Ok(FileContents {
        topics,
        messages,
        zstd: false,
        damage,
    })
}

/// Folds a killed writer's write-ahead log into `path`, leaving one whole file.
pub fn fold_log(path: &Path) -> Result<(), BagError> {
    let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_WRITE)
        .map_err(|e| BagError::io(path, e))?;
    conn.execute_batch("PRAGMA wal_checkpoint(TRUNCATE); PRAGMA journal_mode=DELETE")
        .map_err(|e| BagError::io(path, e))?;
    conn.close().map_err(|(_, e)| BagError::io(path, e))
}
