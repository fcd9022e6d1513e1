//! Across the link, as a benchmark that prints its figures: two test hosts (network
//! namespaces on a veth pair at MTU 1500, `tests/common/two_hosts.sh`), the plant bridge on
//! the robot's, and from the workstation's:
//! - the control loop through the link: both controllers run on the workstation, so the
//!   bridge's "joint state published -> both commands in" latency is two crossings of the
//!   link plus the controllers' work (p50, p99);
//! - service round trips: a Cyclone DDS client (tests/interop/xhost_peer.py rtt) calling the
//!   bridge's `get_state` and `list_parameters` (85 names: a reply in two fragments) 500 times
//!   each, one call at a time (p50, p99).
//!
//! `cargo bench -p pe_hybrid_nodes --bench cross_host [-- SECONDS]`. Needs root (ip netns) and
//! the venv with cyclonedds (`launch_scripts/setup_debian.sh --python`; or PYTHON=...).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const HOSTS: &str = "pebench";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn hosts(cmd: &str) -> bool {
    Command::new("bash")
        .arg("-c")
        .arg(format!(
            "source '{}/tests/common/two_hosts.sh' && {cmd} {HOSTS}",
            root().display()
        ))
        .status()
        .is_ok_and(|s| s.success())
}

/// `exe` on host `host` (`ws` or `robot`) with that host's DDS settings.
fn on_host(host: &str, exe: &str, args: &[&str], log: &Path) -> Child {
    let addr = if host == "ws" {
        "192.0.2.1"
    } else {
        "192.0.2.2"
    };
    Command::new("ip")
        .args(["netns", "exec", &format!("{HOSTS}_{host}"), "env"])
        .arg(format!("PE_HYBRID_DDS_INTERFACES={addr}"))
        .args([
            "ROS_DOMAIN_ID=62",
            "ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET",
            "RMW_IMPLEMENTATION=rmw_cyclonedds_cpp",
        ])
        .arg(exe)
        .args(args)
        .env_remove("ROS_LOCALHOST_ONLY")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("log file"))
        .spawn()
        .expect("ip netns exec runs")
}

/// The two test hosts, removed (with whatever still runs in them) when dropped, a panic
/// included.
struct Hosts;

impl Hosts {
    fn up() -> Option<Self> {
        let h = Hosts;
        hosts("two_hosts_up").then_some(h)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        hosts("two_hosts_down");
    }
}

fn rtt(python: &str, service: &str) -> serde_json::Value {
    let out = Command::new("ip")
        .args(["netns", "exec", &format!("{HOSTS}_ws"), "env"])
        .args(["PE_PEER_ADDRESS=192.0.2.1", "PE_PEER_PEERS=192.0.2.2"])
        .args(["ROS_DOMAIN_ID=62", python])
        .arg(root().join("tests/interop/xhost_peer.py"))
        .args([
            "rtt",
            "--node",
            "/pe_arm/plant_bridge",
            "--service",
            service,
            "--mapping",
            "cyclone",
            "--count",
            "500",
        ])
        .output()
        .expect("the Cyclone peer runs");
    serde_json::from_slice(&out.stdout).unwrap_or_else(
        |_| serde_json::json!({"error": String::from_utf8_lossy(&out.stderr).to_string()}),
    )
}

fn main() {
    let seconds: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(20.0);
    let python = std::env::var("PYTHON")
        .unwrap_or_else(|_| root().join(".venv/bin/python").display().to_string());
    let Some(test_hosts) = Hosts::up() else {
        eprintln!("cannot make the two test hosts (root and iproute2 needed)");
        std::process::exit(2);
    };
    let dir = std::env::temp_dir().join(format!("pe_hybrid_xhost_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let params = root().join("params/pe_arm.yaml").display().to_string();
    let stats = dir.join("bridge.json");
    let p = ["--ros-args", "--params-file", params.as_str()];
    let mut controllers = vec![
        on_host(
            "ws",
            env!("CARGO_BIN_EXE_pam_converter"),
            &p,
            &dir.join("pam.log"),
        ),
        on_host(
            "ws",
            env!("CARGO_BIN_EXE_motor_stabilizer"),
            &p,
            &dir.join("motor.log"),
        ),
    ];
    std::thread::sleep(Duration::from_secs(2));
    let stats_arg = format!("stats_file:={}", stats.display());
    let mut args = p.to_vec();
    args.extend(["-p", stats_arg.as_str(), "-p", "wait_for_subscribers:=2"]);
    let mut bridge = on_host(
        "robot",
        env!("CARGO_BIN_EXE_plant_bridge"),
        &args,
        &dir.join("bridge.log"),
    );
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let get_state = rtt(&python, "get_state");
    let list = rtt(&python, "list_parameters");
    let _ = Command::new("kill")
        .args(["-INT", &bridge.id().to_string()])
        .status();
    let _ = bridge.wait();
    for c in &mut controllers {
        let _ = c.kill();
        let _ = c.wait();
    }
    drop(test_hosts);
    let v: serde_json::Value = std::fs::read_to_string(&stats)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| {
            eprintln!("the bridge wrote no figures: see {}", dir.display());
            std::process::exit(1)
        });
    let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    println!("across the link (two network namespaces, veth at MTU 1500), {seconds} s at 250 Hz:");
    println!(
        "  control loop through the link (joint state out -> both commands back): p50 {:.0} us, p99 {:.0} us, max {:.0} us over {} steps",
        f(&v, "latency_us_p50"),
        f(&v, "latency_us_p99"),
        f(&v, "latency_us_max"),
        v["steps_answered"]
    );
    for (name, r) in [
        ("get_state", &get_state),
        ("list_parameters (fragmented reply)", &list),
    ] {
        println!(
            "  service round trip, {name}: p50 {:.0} us, p99 {:.0} us, max {:.0} us ({} calls, {} unanswered){}",
            f(r, "rtt_us_p50"),
            f(r, "rtt_us_p99"),
            f(r, "rtt_us_max"),
            r["count"],
            r["unanswered"],
            r.get("error").map_or(String::new(), |e| format!(" error: {e}"))
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
