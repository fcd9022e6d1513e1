//! The hardware path as a benchmark that prints its figures:
//! 1. the UDP round trip on loopback, board to bridge and back, with the bridge's packet
//!    work in it (decode, calibrate, velocity, safety layer, encode): p50, p99, max;
//! 2. at 250 Hz in real time, with `pe_board_emulator`, the plant bridge in `mode: hardware`
//!    and both controllers over DDS: from a sensor packet's arrival at the bridge to the
//!    command packet answering it (both controllers in between): p50, p99, max, and the
//!    period's jitter.
//!
//! `cargo bench -p pe_hybrid_nodes --bench hardware_loop [-- SECONDS]`. Needs root (or
//! unprivileged user namespaces): it runs in a private network namespace with only lo.

#[path = "common/netns.rs"]
mod netns;
#[path = "common/node.rs"]
mod node;
use pe_hybrid::hardware::frontend::BoardFrontEnd;
use pe_hybrid::hardware::{Calibration, CommandPacket, SensorPacket, COMMAND_PACKET_LEN};
use pe_hybrid::model::ModelParams;
use pe_hybrid::safety::guard::Arbitration;
use pe_hybrid::safety::{Guard, SafetyConfig};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn udp_round_trip(rounds: u32) {
    let board = UdpSocket::bind("127.0.0.1:0").unwrap();
    let bridge = UdpSocket::bind("127.0.0.1:0").unwrap();
    board.connect(bridge.local_addr().unwrap()).unwrap();
    bridge.connect(board.local_addr().unwrap()).unwrap();
    let model = ModelParams::default();
    let cal = Calibration::default();
    let mut front = BoardFrontEnd::new(&cal, &model, 40.0);
    let mut guard = Guard::new(
        SafetyConfig::default(),
        Arbitration {
            period: 0.004,
            command_timeout_periods: 3,
            safe_together: true,
            pressure_range: (0.0, 0.6),
            motor_range: 300.0,
            inertia: 0.75,
            mgl: 16.4808,
        },
    );
    let mut buf = [0u8; 2048];
    let mut us = Vec::with_capacity(rounds as usize);
    for k in 0..rounds {
        let t0 = Instant::now();
        let p = SensorPacket {
            sequence: k,
            board_time_us: u64::from(k) * 4000,
            encoder_count: (k % 5000) as i32,
            load_cell_adc: 3000,
            pressure_adc: 9000,
            supply_pressure_adc: 40000,
            inputs: 0,
            status: 0,
            faults: 0,
        };
        board.send(&p.encode()).unwrap();
        let n = bridge.recv(&mut buf).unwrap();
        let s = front.accept(&buf[..n]).unwrap();
        guard.sensor(s.snapshot.time, &s.snapshot);
        if k == 0 {
            guard.activate(0.0).unwrap();
        }
        guard.offer_pressure(0.2, s.snapshot.time).unwrap();
        guard.offer_motor(5.0, s.snapshot.time).unwrap();
        let d = guard.decide();
        bridge.send(&front.command(&d)).unwrap();
        let n = board.recv(&mut buf).unwrap();
        assert_eq!(n, COMMAND_PACKET_LEN);
        let c = CommandPacket::decode(&buf[..n]).unwrap();
        assert_eq!(c.answers, k);
        us.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    us.sort_by(f64::total_cmp);
    println!("UDP round trip on loopback, board -> bridge packet work -> board, {rounds} rounds:");
    println!(
        "  p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        percentile(&us, 0.5),
        percentile(&us, 0.99),
        us[us.len() - 1]
    );
}

fn full_path(seconds: f64) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let param = |f: &str| root.join("params").join(f);
    let stats = std::env::temp_dir().join(format!("pe_hybrid_hw_{}.json", std::process::id()));
    let mut emulator = Command::new(env!("CARGO_BIN_EXE_pe_board_emulator"))
        .args(["--bind", "127.0.0.1:7499"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("emulator starts");
    let node = |exe: &str, extra: &[String]| node::spawn(exe, 62, extra);
    let mut controllers = [
        node(env!("CARGO_BIN_EXE_pam_converter"), &[]),
        node(env!("CARGO_BIN_EXE_motor_stabilizer"), &[]),
    ];
    std::thread::sleep(Duration::from_secs(2));
    let mut bridge = node(
        env!("CARGO_BIN_EXE_plant_bridge"),
        &[
            "--params-file".into(),
            param("hardware.yaml").display().to_string(),
            "--params-file".into(),
            param("plant_emulator.yaml").display().to_string(),
            "-p".into(),
            "board.address:=127.0.0.1:7499".into(),
            "-p".into(),
            format!("stats_file:={}", stats.display()),
        ],
    );
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let _ = Command::new("kill")
        .args(["-INT", &bridge.id().to_string()])
        .status();
    let _ = bridge.wait();
    for c in controllers.iter_mut().chain([&mut emulator]) {
        let _ = c.kill();
        let _ = c.wait();
    }
    let text = std::fs::read_to_string(&stats).expect("the plant bridge wrote its figures");
    let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "hardware path at 250 Hz, real time, {seconds} s (emulator, bridge, both controllers):"
    );
    println!(
        "  sensor packets: {} accepted, {} lost; steps answered by both controllers: {}",
        v["link"]["accepted"], v["link"]["lost"], v["steps_answered"]
    );
    println!(
        "  sensor packet -> command packet through both controllers: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
        f("latency_us_p50"),
        f("latency_us_p99"),
        f("latency_us_max")
    );
    println!(
        "  period: mean {:.1} us (nominal {:.0}), std {:.1} us, |jitter| p99 {:.0} us, max {:.0} us",
        f("period_us_mean"),
        f("period_us_nominal"),
        f("period_us_std"),
        f("period_jitter_us_p99"),
        f("period_jitter_us_max")
    );
    let _ = std::fs::remove_file(&stats);
}

fn main() {
    let seconds = netns::seconds_in_loopback_netns(20.0);
    udp_round_trip(20_000);
    full_path(seconds);
}
