//! `pe_board_emulator` end to end: bad flags, a lockstep run against a host over UDP with
//! its log, and a clean stop on SIGTERM.

use pe_hybrid::hardware::{enable, status, CommandPacket, SensorPacket};
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::Duration;

fn emulator() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pe_board_emulator"))
}

#[test]
fn bad_flags_exit_2_naming_the_flag() {
    for (args, needle) in [
        (&["--loss", "1.5"][..], "--loss"),
        (&["--rate", "0"][..], "--rate"),
        (&["--watchdog-ms", "1"][..], "--watchdog-ms"),
        (&["--bind", "nonsense"][..], "--bind"),
        (&["--hardware", "/nonexistent.yaml"][..], "--hardware"),
        (
            &["--stall-every", "0.01", "--stall-ms", "20"][..],
            "--stall-ms",
        ),
        (
            &["--lockstep-timeout-ms", "-1"][..],
            "--lockstep-timeout-ms",
        ),
    ] {
        let o = emulator().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
    let o = emulator().arg("--help").output().unwrap();
    assert!(o.status.success());
    let help = String::from_utf8_lossy(&o.stdout);
    for flag in ["--lockstep", "--reboot-at", "--corrupt", "SIGUSR1"] {
        assert!(help.contains(flag), "help lacks {flag}");
    }
}

/// Spawns the emulator on a free port and returns it with the address from its start-up line.
fn spawn(args: &[&str]) -> (std::process::Child, String) {
    let mut child = emulator()
        .args(["--bind", "127.0.0.1:0"])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .split_whitespace()
        .find(|w| w.starts_with("127.0.0.1:"))
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .trim_end_matches(',')
        .to_string();
    (child, addr)
}

#[test]
fn lockstep_run_with_a_host_writes_one_log_line_per_period() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("board.jsonl");
    let (child, addr) = spawn(&[
        "--lockstep",
        "--lockstep-timeout-ms",
        "5000",
        "--duration",
        "0.4",
        "--log",
        log.to_str().unwrap(),
    ]);
    let host = UdpSocket::bind("127.0.0.1:0").unwrap();
    host.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut seq = 0;
    let mut send = |answers: &SensorPacket, enable: u8| {
        seq += 1;
        let c = CommandPacket {
            sequence: seq,
            board_time_us: answers.board_time_us,
            regulator_dac: 0x4000,
            motor_dac: 0x8000,
            enable,
            answers: answers.sequence,
        };
        host.send_to(&c.encode(), &addr).unwrap();
    };
    send(&SensorPacket::default(), 0); // hello, and re-arm
    let mut buf = [0u8; 64];
    let mut last = SensorPacket::default();
    while last.board_time_us < 400_000 {
        let (n, _) = host.recv_from(&mut buf).unwrap();
        last = SensorPacket::decode(&buf[..n]).unwrap();
        let latched = last.status & (status::BOOTED | status::WATCHDOG_TRIPPED) != 0;
        send(&last, if latched { 0 } else { enable::VALVE });
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(last.sequence, 100);
    assert_ne!(last.status & status::VALVE_ENABLED, 0);
    let text = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 101);
    let end = &lines[100];
    assert_eq!(end["sequence"], 100);
    assert_eq!(end["regulator_dac"], 0x4000);
    assert!((end["regulator_mpa"].as_f64().unwrap() - 0.15).abs() < 1e-9);
    assert_eq!(end["board"]["watchdog_trips"], 0);
    assert!(end["pressure"].as_f64().unwrap() > 0.05);
}

#[cfg(unix)]
#[test]
fn sigterm_stops_cleanly_and_flushes_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("board.jsonl");
    let (child, _) = spawn(&["--log", log.to_str().unwrap()]);
    std::thread::sleep(Duration::from_millis(300));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{:?}", o.status);
    let text = std::fs::read_to_string(&log).unwrap();
    let n = text.lines().count();
    assert!(n >= 2, "{n} lines");
    // Every line complete.
    for l in text.lines() {
        serde_json::from_str::<serde_json::Value>(l).unwrap();
    }
    assert!(String::from_utf8_lossy(&o.stderr).contains("stopped after"));
}
