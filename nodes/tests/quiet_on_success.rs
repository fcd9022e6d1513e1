//! A successful run prints nothing at ERROR or WARN level: the nodes from start to shutdown,
//! and every command-line tool a user runs against them. A real error still prints, and
//! names what went wrong.

mod common;

use common::ros_command;
use common::suite::Suite;
use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

const DOMAIN: u16 = 41;

/// The lines of `text` that a user reads as a warning or a failure.
fn noisy_lines(text: &str) -> Vec<&str> {
    text.lines()
        .filter(|l| {
            let lower = l.trim_start().to_ascii_lowercase();
            l.contains("[ERROR]")
                || l.contains("[WARN]")
                || lower.starts_with("error")
                || lower.starts_with("warning")
                || l.contains("panicked")
        })
        .collect()
}

/// Runs `c`, which must succeed and print nothing noisy on stdout or stderr.
fn quietly(what: &str, c: &mut Command) -> Output {
    let out = c.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{what} failed: {stderr}");
    for text in [&stderr, &stdout] {
        let noisy = noisy_lines(text);
        assert!(noisy.is_empty(), "{what} succeeded but printed {noisy:#?}");
    }
    out
}

fn tool(exe: &str) -> Command {
    ros_command(exe, DOMAIN)
}

#[test]
fn noisy_lines_are_the_ones_a_user_reads_as_failure() {
    let text = "[INFO] [/pe_arm/planner]: serving\n\
                [WARN] [/pe_arm/plant_bridge]: no fresh commands\n\
                [ERROR] [pe_request] [dds rustdds]: Cannot remove Reader\n\
                error: --freq -1: must be at least 0\n\
                executed plan 3: 2500 samples, 0 errors\n";
    assert_eq!(noisy_lines(text).len(), 3);
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn a_successful_session_prints_no_error_or_warning() {
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    let bag = dir.path().join("excite");
    let mut suite = Suite::start_logged(DOMAIN, true, &logs);
    suite.spawn_with(
        "recorder",
        &[
            format!("output:={}", bag.display()),
            "progress_period:=60.0".into(),
        ],
    );
    std::thread::sleep(Duration::from_secs(3));
    for n in [
        "planner",
        "pam_converter",
        "motor_stabilizer",
        "plant_bridge",
    ] {
        suite.spawn(n);
    }
    let request = env!("CARGO_BIN_EXE_pe_request");
    quietly(
        "pe_request swing",
        tool(request).args(["swing", "--freq", "2", "--duration", "4", "--timeout", "90"]),
    );
    quietly(
        "pe_request excite",
        tool(request).args(["excite", "--duration", "30", "--timeout", "120"]),
    );
    let out = quietly(
        "pe_lifecycle get",
        tool(env!("CARGO_BIN_EXE_pe_lifecycle")).arg("get"),
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("active"));

    // Shut down in the order pe_launch uses: the bridge, the controllers, the planner, the
    // recorder last.
    for n in [
        "plant_bridge",
        "pam_converter",
        "motor_stabilizer",
        "planner",
        "recorder",
    ] {
        suite.interrupt(n);
    }
    for entry in std::fs::read_dir(&logs).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let noisy = noisy_lines(&text);
        assert!(
            noisy.is_empty(),
            "{} printed {noisy:#?}",
            path.file_name().unwrap().to_string_lossy()
        );
        assert!(
            text.contains("shutting down") || text.contains("closed"),
            "{text}"
        );
    }

    let pe_bag = env!("CARGO_BIN_EXE_pe_bag");
    quietly("pe_bag info", Command::new(pe_bag).arg("info").arg(&bag));
    let plot = dir.path().join("plot");
    quietly(
        "pe_bag plot",
        Command::new(pe_bag)
            .arg("plot")
            .arg(&bag)
            .arg("-o")
            .arg(&plot),
    );
    assert!(plot.with_extension("png").exists());
    let model = dir.path().join("identified.yaml");
    quietly(
        "pe_identify",
        Command::new(env!("CARGO_BIN_EXE_pe_identify"))
            .arg(&bag)
            .arg("--out")
            .arg(&model),
    );
    assert!(model.exists());
    quietly(
        "pe_plan swing",
        Command::new(env!("CARGO_BIN_EXE_pe_plan"))
            .args([
                "swing",
                "--freq",
                "2",
                "--duration",
                "2",
                "--quiet",
                "--out",
            ])
            .arg(dir.path().join("plan")),
    );
}

#[test]
fn a_real_error_still_prints_and_names_what_went_wrong() {
    let missing = Path::new("/nonexistent/pe_hybrid/bag");
    let out = Command::new(env!("CARGO_BIN_EXE_pe_bag"))
        .arg("info")
        .arg(missing)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("/nonexistent/pe_hybrid/bag"), "{stderr}");
    assert_eq!(noisy_lines(&stderr).len(), 1, "{stderr}");

    let out = Command::new(env!("CARGO_BIN_EXE_pe_plan"))
        .args(["swing", "--freq", "-1", "--quiet", "--out", "/tmp/unused"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("freq"), "{stderr}");
    assert!(!noisy_lines(&stderr).is_empty(), "{stderr}");
}
