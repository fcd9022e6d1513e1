//! A power cut while recording: the recorder `kill -9`ed in the middle of a 250 Hz recording
//! (the arm in real time, both controllers commanding), for MCAP and sqlite3. What it leaves
//! reads (`pe_bag info`, `play`, `plot`) up to its last complete chunk or transaction, at most
//! `recorder::FLUSH_PERIOD` before the kill, and `pe_bag reindex` makes the bag whole.
//! Runs in tests/run_all.sh's loopback-only network namespace, like the other DDS tests.

use pe_hybrid_nodes::bag::BagReader;
use pe_hybrid_nodes::nodes::recorder::FLUSH_PERIOD;
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

mod common;
use common::suite::Suite;

fn pe_bag(args: &[&std::ffi::OsStr]) -> std::process::Output {
    pe_bag_on(args, 0)
}

/// `pe_bag` with `ROS_DOMAIN_ID` `domain`.
fn pe_bag_on(args: &[&std::ffi::OsStr], domain: u16) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pe_bag"))
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .output()
        .unwrap()
}

fn info(bag: &Path) -> Value {
    let out = pe_bag(&["info".as_ref(), "--json".as_ref(), bag.as_os_str()]);
    assert!(
        out.status.success(),
        "pe_bag info: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn killed_mid_recording(domain: u16, storage: &str) {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("cut");
    let mut suite = Suite::start(domain, false, &[]);
    suite.spawn_with(
        "recorder",
        &[
            format!("output:={}", bag.display()),
            format!("storage:={storage}"),
            "progress_period:=60.0".into(),
        ],
    );
    std::thread::sleep(Duration::from_secs(2));
    for n in ["plant_bridge", "pam_converter", "motor_stabilizer"] {
        suite.spawn(n);
    }
    // Some seconds of the 250 Hz streams, then the power goes.
    std::thread::sleep(Duration::from_secs(8));
    let mut recorder = suite.take("recorder");
    let cut_at = now_ns();
    unsafe { libc::kill(recorder.id() as i32, libc::SIGKILL) };
    recorder.wait().unwrap();

    let before = info(&bag);
    let damage = before["damage"].as_array().unwrap();
    assert_eq!(damage.len(), 1, "{before}");
    assert!(damage[0].as_str().unwrap().contains("reindex"), "{before}");
    let n = before["messages"].as_u64().unwrap();
    // The joint states run at 250 Hz: what is lost is what came after the last flush.
    let mut r = BagReader::open(&bag).unwrap();
    let messages = r.read_all().unwrap();
    assert_eq!(messages.len() as u64, n);
    let js = r
        .topics
        .iter()
        .position(|t| t.name == "/pe_arm/joint_states")
        .expect("joint states recorded");
    let states: Vec<u64> = messages
        .iter()
        .filter(|m| m.topic == js)
        .map(|m| m.log_time)
        .collect();
    assert!(states.len() > 250, "{} joint states", states.len());
    let last = *states.last().unwrap();
    let lost_s = (cut_at - last) as f64 * 1e-9;
    let span_s = (last - states[0]) as f64 * 1e-9;
    println!(
        "{storage}: {n} messages read, {} joint states over {span_s:.2} s; the last {lost_s:.3} s \
         before the kill lost (about {:.0} joint states)",
        states.len(),
        lost_s * 250.0
    );
    // At most one flush period (a chunk, a transaction), and a margin for a loaded host.
    assert!(
        lost_s <= FLUSH_PERIOD.as_secs_f64() + 0.5,
        "{lost_s} s lost before the kill"
    );

    // Replayed (on a domain of its own, away from the suite): every joint state read.
    let out = pe_bag_on(
        &[
            "play".as_ref(),
            bag.as_os_str(),
            "--fast".as_ref(),
            "--delay".as_ref(),
            "0".as_ref(),
            "--linger".as_ref(),
            "0".as_ref(),
            "--json".as_ref(),
            "--topics".as_ref(),
            "/pe_arm/joint_states".as_ref(),
        ],
        domain + 50,
    );
    assert!(
        out.status.success(),
        "pe_bag play: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let played: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        played["published"].as_u64(),
        Some(states.len() as u64),
        "{played}"
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("reindex"),
        "pe_bag play says nothing of the damage: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let plot = dir.path().join("cut_plot");
    let out = pe_bag(&[
        "plot".as_ref(),
        bag.as_os_str(),
        "-o".as_ref(),
        plot.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "pe_bag plot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(plot.with_extension("png").is_file());

    let out = pe_bag(&["reindex".as_ref(), bag.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "pe_bag reindex: {text}");
    assert!(text.contains("repaired:"), "{text}");
    let after = info(&bag);
    assert!(after["damage"].as_array().unwrap().is_empty(), "{after}");
    assert_eq!(after["messages"].as_u64(), Some(n), "{after}");
    assert!(bag.join("metadata.yaml").is_file());
    if storage == "sqlite3" {
        assert!(!bag.join("cut_0.db3-wal").exists());
    }
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn an_mcap_recording_killed_reads_up_to_its_last_chunk_and_reindexes() {
    killed_mid_recording(44, "mcap");
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn a_sqlite3_recording_killed_reads_up_to_its_last_transaction_and_reindexes() {
    killed_mid_recording(45, "sqlite3");
}
