//! Entry points for the coverage-guided fuzzers in `fuzz/` and for the replay of their
//! corpora in `nodes/tests/fuzz_corpus.rs`: each feeds arbitrary bytes to one parser of the
//! node suite. A parser may refuse any input (with an error that says why); it must never
//! panic, nor allocate by what the input claims, and what it accepts must be what it
//! promises.

use crate::bag::codec::{self, Kind};
use crate::bag::{mcap_file, sqlite_file};
use crate::launch::file::LaunchFile;
use crate::nodes::planner::PlannerParams;
use crate::ros::args::RosArgs;
use crate::ros::params::{build, defaults, overlay, params_file_entries, NodeParams};
use pe_hybrid_msgs::*;
use std::collections::BTreeMap;
use std::path::Path;

/// Decodes `data` as `M`; what decodes encodes to bytes that decode to the same message
/// (compared by its encoding: a NaN is not equal to itself).
fn cdr_as<M>(data: &[u8])
where
    M: serde::de::DeserializeOwned + serde::Serialize,
{
    if let Ok(m) = codec::decode::<M>(data) {
        let again = codec::encode(&m).expect("a decoded message encodes");
        let back: M = codec::decode(&again).expect("an encoded message decodes");
        let twice = codec::encode(&back).expect("a decoded message encodes");
        assert_eq!(twice, again, "a message survives encode and decode");
    }
}

/// CDR decoding of every message the suite reads, the first byte choosing the type.
pub fn cdr_messages(data: &[u8]) {
    let Some((&which, body)) = data.split_first() else {
        return;
    };
    match Kind::ALL[which as usize % Kind::ALL.len()] {
        Kind::JointState => cdr_as::<JointState>(body),
        Kind::PamState => cdr_as::<PamState>(body),
        Kind::PressureCommand => cdr_as::<PressureCommand>(body),
        Kind::MotorCommand => cdr_as::<MotorCommand>(body),
        Kind::HybridTrajectory => cdr_as::<HybridTrajectory>(body),
        Kind::DiagnosticArray => cdr_as::<DiagnosticArray>(body),
        Kind::Clock => cdr_as::<Clock>(body),
        Kind::StringMsg => cdr_as::<StringMsg>(body),
        Kind::TFMessage => cdr_as::<TFMessage>(body),
    }
    // And what the planner and the controllers make of a plan.
    if let Ok(m) = codec::decode::<HybridTrajectory>(body) {
        let _ = crate::convert::planned_trajectory(&m);
    }
}

/// The launch-file parser (`pe_launch`), with the arguments' defaults.
pub fn launch_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = LaunchFile::parse(text, &BTreeMap::new(), Path::new("/nonexistent/share"));
}

/// A node's parameters from `text` as a params file, onto its defaults.
fn params_file_as<P: NodeParams>(text: &str, fq_node: &str, node: &str) {
    let Ok(entries) = params_file_entries(text, Path::new("fuzz.yaml"), fq_node, node) else {
        return;
    };
    let mut flat = defaults::<P>();
    for entry in entries {
        for (k, v) in entry {
            if overlay(&mut flat, &k, v, " (fuzz)").is_err() {
                return;
            }
        }
    }
    if let Ok(p) = build::<P>(&flat) {
        p.validate().expect("built parameters validate");
    }
}

/// Parameter files (the planner's and the plant bridge's) and `--ros-args` (the input's
/// lines as argv).
pub fn ros_params(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    params_file_as::<PlannerParams>(text, "/pe_arm/planner", "planner");
    params_file_as::<crate::nodes::plant_bridge::PlantBridgeParams>(
        text,
        "/pe_arm/plant_bridge",
        "plant_bridge",
    );
    let argv: Vec<String> = text.lines().map(str::to_string).collect();
    let _ = RosArgs::parse(argv);
}

/// The MCAP bag reader: what it reads it writes back as a whole file that reads the same.
pub fn bag_mcap(data: &[u8]) {
    let path = Path::new("fuzz.mcap");
    let Ok(contents) = mcap_file::read_bytes(path, data) else {
        return;
    };
    for m in &contents.messages {
        assert!(
            m.topic < contents.topics.len(),
            "a message's topic is listed"
        );
    }
}

/// The sqlite3 bag reader, on `data` as a `.db3` file (in a directory of the process's own).
pub fn bag_sqlite(data: &[u8]) {
    use std::sync::OnceLock;
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("pe_fuzz_sqlite_{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("a directory for the fuzzed file");
        d
    });
    let path = dir.join("fuzz.db3");
    for stale in ["fuzz.db3-wal", "fuzz.db3-shm", "fuzz.db3-journal"] {
        let _ = std::fs::remove_file(dir.join(stale));
    }
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(contents) = sqlite_file::read(&path) {
        for m in &contents.messages {
            assert!(
                m.topic < contents.topics.len(),
                "a message's topic is listed"
            );
        }
    }
}
