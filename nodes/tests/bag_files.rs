//! Bags written and read back without DDS: every storage option, splitting, the MCAP details
//! rosbag2 relies on, what a writer that was never closed leaves and its repair, and clear
//! errors for corrupt and unwritable bags.

use pe_hybrid_msgs::*;
use pe_hybrid_nodes::bag::codec::{self, Kind};
use pe_hybrid_nodes::bag::metadata::MetadataFile;
use pe_hybrid_nodes::bag::{
    reindex, typehash, BagMessage, BagOptions, BagReader, BagWriter, OfferedQos, Storage, TopicInfo,
};
use std::path::Path;

const T0: u64 = 1_765_000_000_000_000_000;

fn js(k: u64) -> JointState {
    JointState {
        header: Header {
            stamp: Time::from_nanos((k * 4_000_000) as i64),
            frame_id: String::new(),
        },
        name: vec!["knee".into()],
        position: vec![0.001 * k as f64],
        velocity: vec![-0.5 + k as f64 * 1e-3],
        effort: vec![(k as f64).sin()],
    }
}

fn pam(k: u64) -> PamState {
    PamState {
        header: Header {
            stamp: Time::from_nanos((k * 4_000_000) as i64),
            frame_id: String::new(),
        },
        pressure: 0.3 + 1e-4 * k as f64,
        pressure_command: 0.31,
        force: 120.0 + k as f64,
        torque: 2.5,
        contraction: 0.1,
    }
}

/// The topics and messages of a 2 s run: joint states and PAM states at 250 Hz, one plan.
fn sample() -> (Vec<TopicInfo>, Vec<BagMessage>) {
    let stream = OfferedQos {
        reliable: true,
        transient_local: false,
        depth: 250,
    };
    let topics = vec![
        TopicInfo::known(
            "/pe_arm/joint_states",
            &Kind::JointState.type_name(),
            vec![stream],
        )
        .unwrap(),
        TopicInfo::known(
            "/pe_arm/pam/state",
            &Kind::PamState.type_name(),
            vec![stream],
        )
        .unwrap(),
        TopicInfo::known(
            "/pe_arm/planner/trajectory",
            &Kind::HybridTrajectory.type_name(),
            vec![OfferedQos {
                reliable: true,
                transient_local: true,
                depth: 1,
            }],
        )
        .unwrap(),
    ];
    let mut msgs = vec![];
    let plan = HybridTrajectory {
        header: Header {
            stamp: Time::from_nanos(40_000_000),
            frame_id: String::new(),
        },
        plan_id: 7,
        dt: 0.004,
        t: (0..400).map(|k| k as f64 * 0.004).collect(),
        theta: vec![0.0; 400],
        theta_dot: vec![0.0; 400],
        tau_pam: vec![1.0; 400],
        u_pam: vec![0.0; 400],
        tau_motor: vec![0.5; 400],
        theta_ref: (0..400).map(|k| (k as f64 * 0.01).sin()).collect(),
        theta_dot_ref: vec![0.0; 400],
        feedback_gains: vec![0.1; 2400],
        tracking_start: 50,
        tracking_end: 350,
        gentle_motor_limit: 30.0,
        hold_at_end: false,
    };
    msgs.push(BagMessage {
        topic: 2,
        log_time: T0,
        publish_time: 40_000_000,
        data: codec::encode(&plan).unwrap(),
    });
    for k in 0..500 {
        let log_time = T0 + 1_000 + k * 4_000_000;
        msgs.push(BagMessage {
            topic: 0,
            log_time,
            publish_time: codec::stamp_ns(&js(k)),
            data: codec::encode(&js(k)).unwrap(),
        });
        msgs.push(BagMessage {
            topic: 1,
            log_time: log_time + 10,
            publish_time: codec::stamp_ns(&pam(k)),
            data: codec::encode(&pam(k)).unwrap(),
        });
    }
    (topics, msgs)
}

fn write(dir: &Path, options: BagOptions) -> MetadataFile {
    let (topics, msgs) = sample();
    let mut w = BagWriter::create(dir, options).unwrap();
    for t in topics {
        w.add_topic(t).unwrap();
    }
    for m in &msgs {
        w.write(m).unwrap();
    }
    w.close().unwrap()
}

fn read_back(dir: &Path) -> (Vec<TopicInfo>, Vec<BagMessage>) {
    let mut r = BagReader::open(dir).unwrap();
    let all = r.read_all().unwrap();
    (r.topics.clone(), all)
}

fn same_messages(dir: &Path, storage: Storage) {
    let (topics, msgs) = sample();
    let (rt, rm) = read_back(dir);
    assert_eq!(rm.len(), msgs.len(), "{}", dir.display());
    for (a, b) in msgs.iter().zip(&rm) {
        assert_eq!(topics[a.topic].name, rt[b.topic].name);
        assert_eq!((a.log_time, &a.data), (b.log_time, &b.data));
        if storage == Storage::Mcap {
            assert_eq!(a.publish_time, b.publish_time);
        }
    }
    for t in &rt {
        assert_eq!(t.type_hash, typehash::rihs01(&t.type_name).unwrap());
        assert!(
            t.definition.contains("MSG: std_msgs/msg/Header"),
            "{}",
            t.name
        );
        assert_eq!(t.offered_qos.len(), 1);
    }
    assert!(rt[2].offered_qos[0].transient_local && !rt[0].offered_qos[0].transient_local);
}

#[test]
fn every_storage_option_round_trips() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, storage, zstd) in [
        ("plain", Storage::Mcap, false),
        ("zstd", Storage::Mcap, true),
        ("sql", Storage::Sqlite3, false),
    ] {
        let dir = tmp.path().join(name);
        let meta = write(
            &dir,
            BagOptions {
                storage,
                zstd,
                ..BagOptions::default()
            },
        );
        let info = &meta.rosbag2_bagfile_information;
        assert_eq!(info.version, 9);
        assert_eq!(info.storage_identifier, storage.identifier());
        assert_eq!(info.message_count, 1001);
        assert_eq!(
            info.relative_file_paths,
            [format!("{name}_0.{}", storage.extension())]
        );
        assert_eq!(info.topics_with_message_count[0].message_count, 500);
        assert_eq!(info.starting_time.nanoseconds_since_epoch, T0);
        assert_eq!(info.duration.nanoseconds, 1_000 + 499 * 4_000_000 + 10);
        // metadata.yaml on disk says the same.
        let on_disk =
            MetadataFile::from_yaml(&std::fs::read_to_string(dir.join("metadata.yaml")).unwrap())
                .unwrap();
        assert_eq!(on_disk, meta);
        same_messages(&dir, storage);
    }
    let plain = std::fs::metadata(tmp.path().join("plain/plain_0.mcap"))
        .unwrap()
        .len();
    let zstd = std::fs::metadata(tmp.path().join("zstd/zstd_0.mcap"))
        .unwrap()
        .len();
    assert!(zstd * 2 < plain, "zstd {zstd} B against plain {plain} B");
}

#[test]
fn mcap_files_carry_what_rosbag2_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("b");
    let meta = write(&dir, BagOptions::default());
    let bytes = std::fs::read(dir.join("b_0.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut schemas: Vec<_> = summary
        .schemas
        .values()
        .map(|s| (s.name.clone(), s.encoding.clone()))
        .collect();
    schemas.sort();
    assert_eq!(
        schemas[0],
        (
            "pe_hybrid_msgs/msg/HybridTrajectory".into(),
            "ros2msg".into()
        )
    );
    for c in summary.channels.values() {
        assert_eq!(c.message_encoding, "cdr");
        assert!(c.metadata["offered_qos_profiles"].contains("reliability: reliable"));
        assert!(c.metadata["topic_type_hash"].starts_with("RIHS01_"));
    }
    // The header record's profile.
    let header = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    match header {
        mcap::records::Record::Header(h) => assert_eq!(h.profile, "ros2"),
        other => panic!("first record {other:?}"),
    }
    // The rosbag2 metadata record holds the bag's metadata.
    assert_eq!(summary.metadata_indexes.len(), 1);
    let m = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(m.name, "rosbag2");
    assert_eq!(m.metadata["ROS_DISTRO"], BagOptions::default().ros_distro);
    let inner = MetadataFile::from_yaml(&m.metadata["serialized_metadata"]).unwrap();
    assert_eq!(
        inner.rosbag2_bagfile_information.message_count,
        meta.rosbag2_bagfile_information.message_count
    );
    // Log time is the receive time, publish time the stamp.
    let first_js = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .find(|m| m.channel.topic == "/pe_arm/joint_states")
        .unwrap();
    assert_eq!((first_js.log_time, first_js.publish_time), (T0 + 1_000, 0));
}

#[test]
fn splits_by_size_and_by_duration_lose_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, storage, size, duration, files) in [
        ("size", Storage::Mcap, 20_000, 0.0, 4..=8),
        ("time", Storage::Sqlite3, 0, 0.5, 4..=4),
    ] {
        let dir = tmp.path().join(name);
        let meta = write(
            &dir,
            BagOptions {
                storage,
                max_bag_size: size,
                max_bag_duration: duration,
                ..BagOptions::default()
            },
        );
        let info = &meta.rosbag2_bagfile_information;
        assert!(
            files.contains(&info.files.len()),
            "{name}: {} files",
            info.files.len()
        );
        assert_eq!(
            info.files.iter().map(|f| f.message_count).sum::<u64>(),
            1001
        );
        for (i, f) in info.files.iter().enumerate() {
            assert_eq!(f.path, format!("{name}_{i}.{}", storage.extension()));
            assert!(dir.join(&f.path).is_file());
        }
        same_messages(&dir, storage);
    }
}

#[test]
fn truncated_and_corrupt_bags_are_named_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("t");
    write(&dir, BagOptions::default());
    let file = dir.join("t_0.mcap");
    std::fs::write(&file, b"this is not an mcap file at all").unwrap();
    let e = BagReader::open(&dir)
        .unwrap()
        .read_all()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("t_0.mcap") && e.contains("not an MCAP file"),
        "{e}"
    );

    // Cut in half: the messages before the cut read, then the count in metadata.yaml names
    // the bag short, and the file that stops early.
    let cut = tmp.path().join("c");
    write(&cut, BagOptions::default());
    let file = cut.join("c_0.mcap");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let e = BagReader::open(&cut)
        .unwrap()
        .read_all()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("truncated?") && e.contains("c_0.mcap: the file stops after"),
        "{e}"
    );

    let sql = tmp.path().join("s");
    write(
        &sql,
        BagOptions {
            storage: Storage::Sqlite3,
            ..BagOptions::default()
        },
    );
    let db = sql.join("s_0.db3");
    let bytes = std::fs::read(&db).unwrap();
    std::fs::write(&db, &bytes[..bytes.len() / 3]).unwrap();
    let e = BagReader::open(&sql)
        .unwrap()
        .read_all()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("s_0.db3") && e.contains("not a readable bag"),
        "{e}"
    );

    std::fs::remove_file(&db).unwrap();
    let e = BagReader::open(&sql).err().unwrap().to_string();
    assert!(e.contains("s_0.db3") && e.contains("missing"), "{e}");

    std::fs::write(sql.join("metadata.yaml"), "rosbag2_bagfile_information: [").unwrap();
    let e = BagReader::open(&sql).err().unwrap().to_string();
    assert!(e.contains("metadata.yaml"), "{e}");
}

/// A writer killed mid-recording (never closed: `forget` runs no destructor, as `kill -9`
/// runs none) leaves an MCAP file without its summary and footer, its last chunk unwritten.
/// It reads up to its last complete record (a compressed chunk: its last complete chunk), at
/// any length it was cut to; `reindex` makes it whole, with a `metadata.yaml` that counts
/// what it holds.
#[test]
fn an_mcap_file_never_closed_reads_up_to_its_last_chunk_and_reindex_makes_it_whole() {
    for zstd in [false, true] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("k");
        let (topics, msgs) = sample();
        let options = BagOptions {
            zstd,
            ..BagOptions::default()
        };
        let mut w = BagWriter::create(&dir, options).unwrap();
        for t in topics {
            w.add_topic(t).unwrap();
        }
        // Chunks of 100 messages; the last 37 in a chunk never finished.
        let mut flushed = vec![0];
        for (i, m) in msgs[..msgs.len() - 37].iter().enumerate() {
            w.write(m).unwrap();
            if (i + 1) % 100 == 0 {
                w.flush().unwrap();
                flushed.push(i + 1);
            }
        }
        for m in &msgs[msgs.len() - 37..] {
            w.write(m).unwrap();
        }
        std::mem::forget(w);
        let kept = *flushed.last().unwrap();

        let mut r = BagReader::open(&dir).unwrap();
        let read = r.read_all().unwrap();
        assert_eq!(read.len(), kept, "zstd {zstd}");
        assert_eq!(r.damage.len(), 1, "{:?}", r.damage);
        assert!(
            r.damage[0].contains("k_0.mcap") && r.damage[0].contains("reindex"),
            "{:?}",
            r.damage
        );
        for (a, b) in msgs.iter().zip(&read) {
            assert_eq!((a.log_time, &a.data), (b.log_time, &b.data));
        }

        // Cut anywhere: the messages before the cut, in order, never an error; compressed,
        // those of the chunks before it.
        let file = dir.join("k_0.mcap");
        let bytes = std::fs::read(&file).unwrap();
        let cut_dir = tmp.path().join("cut");
        std::fs::create_dir(&cut_dir).unwrap();
        let cut = cut_dir.join("cut_0.mcap");
        let mut before = 0;
        for k in 1..40 {
            let len = 8 + (bytes.len() - 8) * k / 40;
            std::fs::write(&cut, &bytes[..len]).unwrap();
            let mut r = BagReader::open(&cut).unwrap();
            let got = r.read_all().unwrap();
            assert_eq!(r.damage.len(), 1, "cut at {len}");
            assert!(
                got.len() >= before && got[..] == read[..got.len()],
                "cut at {len}"
            );
            if zstd {
                assert!(flushed.contains(&got.len()), "cut at {len}: {}", got.len());
            }
            before = got.len();
        }

        let done = reindex::reindex(&dir).unwrap();
        assert_eq!(done.files.len(), 1);
        assert!(done.files[0].repaired.is_some());
        assert_eq!(
            done.metadata.rosbag2_bagfile_information.message_count,
            kept as u64
        );
        let mut r = BagReader::open(&dir).unwrap();
        let again = r.read_all().unwrap();
        assert!(r.damage.is_empty(), "{:?}", r.damage);
        assert_eq!(again, read);
        assert!(r.metadata.is_some());
        // The topics keep their definitions, hashes and QoS.
        for t in &r.topics {
            assert_eq!(t.type_hash, typehash::rihs01(&t.type_name).unwrap());
            assert!(
                !t.definition.is_empty() && !t.offered_qos.is_empty(),
                "{t:?}"
            );
        }
        // A whole bag is left as it is.
        let whole = std::fs::read(&file).unwrap();
        let done = reindex::reindex(&dir).unwrap();
        assert!(done.files[0].repaired.is_none());
        assert_eq!(std::fs::read(&file).unwrap(), whole);
    }
}

#[test]
fn unwritable_outputs_are_named_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("a_file");
    std::fs::write(&file, "x").unwrap();
    let e = BagWriter::create(&file.join("bag"), BagOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("a_file/bag") && e.contains("cannot create"),
        "{e}"
    );
    let e = BagWriter::create(tmp.path(), BagOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("already exists"), "{e}");
    let e = BagWriter::create(
        &tmp.path().join("z"),
        BagOptions {
            storage: Storage::Sqlite3,
            zstd: true,
            ..BagOptions::default()
        },
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("zstd"), "{e}");
}

fn pe_bag(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pe_bag"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn pe_bag_info_and_plot_from_the_command_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    write(
        &dir,
        BagOptions {
            zstd: true,
            ..BagOptions::default()
        },
    );
    let out = pe_bag(&["info".as_ref(), "--json".as_ref(), dir.as_os_str()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(info["messages"], 1001);
    assert_eq!(info["topics"][0]["count"], 500);
    assert_eq!(info["storage"], "mcap");

    let prefix = tmp.path().join("fig");
    let out = pe_bag(&[
        "plot".as_ref(),
        "-o".as_ref(),
        prefix.as_os_str(),
        dir.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let png = std::fs::read(prefix.with_extension("png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(prefix.with_extension("svg")).unwrap();
    assert!(svg.contains("pressure [MPa]") && svg.contains("reference"));

    // A bag with no joint states has nothing to plot: said, exit code 2.
    let empty = tmp.path().join("empty");
    BagWriter::create(&empty, BagOptions::default())
        .unwrap()
        .close()
        .unwrap();
    let out = pe_bag(&["plot".as_ref(), empty.as_os_str()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no sensor_msgs/msg/JointState"));

    // Nothing there at all.
    let out = pe_bag(&["info".as_ref(), "/nonexistent/bag".as_ref()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/bag: no such bag"));
}
