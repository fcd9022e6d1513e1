//! The control loop over DDS on loopback, as a benchmark that prints its figures: the latency
//! from the plant bridge publishing a joint state to its holding both commands computed from
//! it (p50, p99, max), and the jitter of the 250 Hz period, over a real-time run.
//!
//! `cargo bench -p pe_hybrid_nodes --bench control_loop [-- SECONDS]`. Needs root (or
//! unprivileged user namespaces): it runs every node in a private network namespace that has
//! only loopback.

#[path = "common/netns.rs"]
mod netns;
#[path = "common/node.rs"]
mod node;

use std::process::Command;
use std::time::Duration;

fn main() {
    let seconds = netns::seconds_in_loopback_netns(20.0);
    let stats = std::env::temp_dir().join(format!("pe_hybrid_loop_{}.json", std::process::id()));
    let node = |exe: &str, extra: &[String]| node::spawn(exe, 61, extra);
    let mut controllers = vec![
        node(env!("CARGO_BIN_EXE_pam_converter"), &[]),
        node(env!("CARGO_BIN_EXE_motor_stabilizer"), &[]),
    ];
    std::thread::sleep(Duration::from_secs(2));
    let mut plant = node(
        env!("CARGO_BIN_EXE_plant_bridge"),
        &["-p".into(), format!("stats_file:={}", stats.display())],
    );
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let _ = Command::new("kill")
        .args(["-INT", &plant.id().to_string()])
        .status();
    let _ = plant.wait();
    for c in &mut controllers {
        let _ = c.kill();
        let _ = c.wait();
    }
    let text = std::fs::read_to_string(&stats).expect("the plant bridge wrote its figures");
    let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    println!("control loop over DDS (loopback), real time at 250 Hz, {seconds} s:");
    println!(
        "  steps answered by both controllers: {}",
        v["steps_answered"]
    );
    println!(
        "  joint state -> both commands: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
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
