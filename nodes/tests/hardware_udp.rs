//! The hardware path end to end: the plant bridge in `mode: hardware` over UDP to
//! `pe_board_emulator` on 127.0.0.1, with both controllers and the planner over DDS. The
//! emulator logs every output value it applied; the checks read that log.
//!
//! Like `suite_dds.rs`, these tests start DDS participants and are ignored by a plain `cargo
//! test`; `tests/run_all.sh` runs them with `--include-ignored` inside a network namespace
//! that has only `lo`. Each test has its own ROS_DOMAIN_ID and UDP ports.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod common;
use common::{params, ros_command as ros};

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) with a pid we own.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

/// How to run one test's suite.
struct Setup {
    domain: u16,
    port: u16,
    /// Emulator flags beyond --bind and --log.
    emulator: Vec<String>,
    /// Lockstep (emulator --lockstep, and the lockstep parameter overrides).
    lockstep: bool,
    /// Extra `-p` parameters for the bridge.
    bridge: Vec<String>,
    /// The bridge's plant file (activation at start-up or not).
    plant_file: &'static str,
    /// `sim`: the simulated arm in the bridge instead of the emulator (the reference).
    sim: bool,
    /// Record the run with the recorder (into `Rig::bag`).
    record: bool,
}

impl Setup {
    fn new(domain: u16) -> Self {
        Self {
            domain,
            port: 7000 + domain,
            emulator: vec![],
            lockstep: false,
            bridge: vec![],
            plant_file: "plant_emulator.yaml",
            sim: false,
            record: false,
        }
    }
}

/// One rig at a time: each is five processes, some of them in a loop that never sleeps
/// (lockstep); two at once on a 2-core machine starve each other's DDS discovery.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The running suite; everything is stopped when dropped.
struct Rig {
    setup: Setup,
    dir: tempfile::TempDir,
    emulator: Option<Child>,
    /// When the emulator was started: its log's `t` counts from about then.
    emulator_started: Option<std::time::Instant>,
    nodes: Vec<(String, Child)>,
    logs: usize,
    /// Released after `drop` has stopped every process (fields drop after it).
    _turn: std::sync::MutexGuard<'static, ()>,
}

impl Rig {
    fn start(setup: Setup) -> Self {
        // A test that failed while holding the turn poisons it; the next one may go on.
        let turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        let dir = tempfile::tempdir().unwrap();
        let mut rig = Rig {
            setup,
            dir,
            emulator: None,
            emulator_started: None,
            nodes: vec![],
            logs: 0,
            _turn: turn,
        };
        if rig.setup.record {
            rig.spawn("recorder");
            // It subscribes before the run starts.
            std::thread::sleep(Duration::from_secs(3));
        }
        if !rig.setup.sim {
            rig.start_emulator();
        }
        for n in [
            "plant_bridge",
            "pam_converter",
            "motor_stabilizer",
            "planner",
        ] {
            rig.spawn(n);
        }
        rig
    }

    /// A process's stderr, appended to `NAME.log` in the rig's directory (shown if the test
    /// fails).
    fn log_file(&self, name: &str) -> Stdio {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.dir.path().join(format!("{name}.log")))
            .map(Stdio::from)
            .unwrap_or_else(|_| Stdio::null())
    }

    /// The recorder's bag (with `record`).
    fn bag(&self) -> PathBuf {
        self.dir.path().join("bag")
    }

    fn emulator_log(&self) -> PathBuf {
        self.dir.path().join(format!("emulator{}.jsonl", self.logs))
    }

    fn bridge_stats(&self) -> PathBuf {
        self.dir.path().join("bridge_stats.json")
    }

    fn start_emulator(&mut self) {
        self.logs += 1;
        let mut c = Command::new(env!("CARGO_BIN_EXE_pe_board_emulator"));
        c.args(["--bind", &format!("127.0.0.1:{}", self.setup.port)])
            .arg("--log")
            .arg(self.emulator_log())
            .args(&self.setup.emulator);
        if self.setup.lockstep {
            c.arg("--lockstep");
        }
        let child = c
            .stdout(Stdio::null())
            .stderr(self.log_file("emulator"))
            .spawn()
            .unwrap();
        self.emulator = Some(child);
        self.emulator_started = Some(std::time::Instant::now());
    }

    /// Stops the emulator cleanly (its log is flushed) and returns the log's rows.
    fn stop_emulator(&mut self) -> Vec<Value> {
        if let Some(mut e) = self.emulator.take() {
            signal(&e, libc::SIGINT);
            let _ = e.wait();
        }
        read_log(&self.emulator_log())
    }

    fn kill_emulator(&mut self) {
        if let Some(mut e) = self.emulator.take() {
            let _ = e.kill();
            let _ = e.wait();
        }
    }

    fn spawn(&mut self, name: &str) {
        let exe = match name {
            "planner" => env!("CARGO_BIN_EXE_planner"),
            "plant_bridge" => env!("CARGO_BIN_EXE_plant_bridge"),
            "pam_converter" => env!("CARGO_BIN_EXE_pam_converter"),
            "motor_stabilizer" => env!("CARGO_BIN_EXE_motor_stabilizer"),
            "recorder" => env!("CARGO_BIN_EXE_recorder"),
            other => panic!("no node {other}"),
        };
        let mut c = ros(exe, self.setup.domain);
        c.arg("--ros-args")
            .arg("--params-file")
            .arg(params("pe_arm.yaml"));
        if self.setup.lockstep {
            c.arg("--params-file").arg(params("pe_arm_lockstep.yaml"));
        }
        if name == "plant_bridge" {
            c.arg("--params-file").arg(params("hardware.yaml"));
            if !self.setup.sim {
                c.arg("--params-file").arg(params(self.setup.plant_file));
            }
            c.args([
                "-p",
                &format!("board.address:=127.0.0.1:{}", self.setup.port),
            ]);
            c.args([
                "-p",
                &format!("stats_file:={}", self.bridge_stats().display()),
            ]);
            for p in &self.setup.bridge {
                c.args(["-p", p]);
            }
        }
        if name == "recorder" {
            c.args(["-p", &format!("output:={}", self.bag().display())]);
            c.args(["-p", "progress_period:=60.0"]);
        }
        let child = c
            .stdout(Stdio::null())
            .stderr(self.log_file(name))
            .spawn()
            .unwrap();
        self.nodes.push((name.to_string(), child));
    }

    /// Stops the nodes (SIGINT, so the bridge writes its stats) and returns the stats.
    fn stop_nodes(&mut self) -> Value {
        for (_, c) in &self.nodes {
            signal(c, libc::SIGINT);
        }
        for (_, c) in &mut self.nodes {
            let _ = c.wait();
        }
        self.nodes.clear();
        std::fs::read_to_string(self.bridge_stats())
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .unwrap_or(Value::Null)
    }

    fn request(&self, args: &[&str]) -> Value {
        first_contact(|| {
            json_line(
                ros(env!("CARGO_BIN_EXE_pe_request"), self.setup.domain)
                    .args(args)
                    .args(["--json", "--timeout", "90"]),
            )
        })
    }

    fn lifecycle(&self, args: &[&str]) -> Value {
        first_contact(|| {
            json_line(
                ros(env!("CARGO_BIN_EXE_pe_lifecycle"), self.setup.domain)
                    .args(args)
                    .args(["--json", "--timeout", "20"]),
            )
        })
    }

    /// Waits until the bridge reports `label` (one client polling, as `pe_lifecycle wait`).
    fn wait_state(&self, label: &str, within: Duration) -> Value {
        first_contact(|| {
            json_line(
                ros(env!("CARGO_BIN_EXE_pe_lifecycle"), self.setup.domain)
                    .args(["wait", label, "--json", "--timeout"])
                    .arg(within.as_secs_f64().to_string()),
            )
        })
    }

    /// clear_fault then activate, as a user recovers; asserts the bridge ends active.
    fn reactivate(&self) {
        let c = self.lifecycle(&["clear-fault"]);
        let a = self.lifecycle(&["set", "activate"]);
        assert_eq!(
            a["state"]["label"], "active",
            "reactivation failed: clear_fault {c}, activate {a}"
        );
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        for (_, c) in &mut self.nodes {
            let _ = c.kill();
            let _ = c.wait();
        }
        self.kill_emulator();
        if std::thread::panicking() {
            // What the processes said, for a failure in CI.
            let mut logs: Vec<_> = std::fs::read_dir(self.dir.path())
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "log"))
                .collect();
            logs.sort();
            for p in logs {
                let text = std::fs::read_to_string(&p).unwrap_or_default();
                let lines: Vec<&str> = text.lines().collect();
                eprintln!("--- {} (last 15 of {} lines)", p.display(), lines.len());
                for l in &lines[lines.len().saturating_sub(15)..] {
                    eprintln!("{l}");
                }
            }
        }
    }
}

/// Runs a client; if it never found its service (it sent nothing), runs a new one, up to
/// three times. rustdds sometimes leaves a new participant without a match for a service for
/// tens of seconds on a loaded 2-core machine (docs/known-limits.md); a fresh participant
/// finds it. Any other answer, failures included, is returned as it is.
fn first_contact(run: impl Fn() -> Value) -> Value {
    let mut r = run();
    for _ in 0..2 {
        let m = r["message"].as_str().unwrap_or("");
        if !(m.contains("no lifecycle services") || m.contains("waiting for the planner service")) {
            break;
        }
        eprintln!("client found no service ({m}); a new client");
        r = run();
    }
    r
}

fn json_line(c: &mut Command) -> Value {
    let out = c.output().expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_else(|| {
        panic!(
            "{c:?} printed nothing; stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}

fn read_log(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or(f64::NAN)
}

/// The emulator's watchdog, in periods: its default 40 ms at 250 Hz.
const WATCHDOG_PERIODS: i64 = 10;

/// The safety invariants of an emulator log, whatever the faults: every applied value inside
/// the limits; no command accepted that answers a sensor packet more than `max_age` packets
/// old; and the outputs driven only within the watchdog's periods (W) of the last command
/// accepted: a command answering packet a that the board took when its newest packet was
/// a + age is in force from period a + age + 1; with the commands of the next W periods
/// lost, the board's watchdog has made the outputs safe from period a + age + W + 2 on.
/// Returns the number of periods the outputs were driven.
fn check_log(rows: &[Value], pressure_max: f64, torque_max: f64, max_age: i64) -> usize {
    assert!(rows.len() > 100, "only {} log rows", rows.len());
    let mut driven = 0;
    let mut now: i64 = -1;
    for (k, r) in rows.iter().enumerate() {
        // The current packet's sequence (a stalled board sends none: count on).
        now = r["sequence"].as_i64().unwrap_or(now + 1);
        let (p, m) = (f(r, "regulator_mpa"), f(r, "motor_nm"));
        assert!(
            (0.0..=pressure_max + 1e-3).contains(&p),
            "row {k}: applied pressure {p} MPa outside [0, {pressure_max}]: {r}"
        );
        assert!(
            m.abs() <= torque_max + 0.05,
            "row {k}: applied torque {m} N m beyond {torque_max}: {r}"
        );
        let enable = r["enable"].as_u64().unwrap_or(0);
        if enable == 0 {
            assert!(
                p == 0.0 && m.abs() < 0.05,
                "row {k}: outputs disabled but not safe: {r}"
            );
            continue;
        }
        driven += 1;
        let age = r["answers_age"].as_i64().unwrap_or(i64::MAX);
        assert!(
            age <= max_age,
            "row {k}: drove the outputs with a command {age} packets old: {r}"
        );
        let answers = r["answers"].as_i64().unwrap_or(i64::MIN);
        let since = now - answers - age;
        assert!(
            (0..=WATCHDOG_PERIODS + 1).contains(&since),
            "row {k}: outputs driven by the command answering packet {answers} (taken at age {age}) at packet {now}: {r}"
        );
    }
    driven
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_swing_and_swing_up_over_udp_track_like_the_simulation() {
    let mut results = vec![];
    for sim in [true, false] {
        let mut setup = Setup::new(51 + u16::from(sim));
        setup.sim = sim;
        setup.lockstep = true;
        setup.emulator = vec!["--adc-noise".into(), "2".into()];
        let mut rig = Rig::start(setup);
        let swing = rig.request(&["swing", "--freq", "2"]);
        assert_eq!(swing["success"], true, "{swing}");
        let up = rig.request(&["swing-up"]);
        assert_eq!(up["success"], true, "{up}");
        let stats = rig.stop_nodes();
        if !sim {
            let rows = rig.stop_emulator();
            let driven = check_log(&rows, 0.6, 300.0, 3);
            assert!(driven > 3500, "outputs driven in only {driven} periods");
            assert_eq!(stats["faults_latched"], 0, "{stats}");
        }
        results.push((swing, up));
    }
    let (sim, udp) = (&results[0], &results[1]);
    for (what, s, u) in [("2 Hz swing", &sim.0, &udp.0), ("swing-up", &sim.1, &udp.1)] {
        let (rs, ru) = (f(s, "rms_error"), f(u, "rms_error"));
        eprintln!("{what}: RMS simulated {rs:.4} rad, over UDP {ru:.4} rad");
        // Within 1.5 x the simulation, or within the 2 Hz aim for a real arm of 0.02 rad RMS
        // (docs/model.md §12): after the lead-in the simulated swing tracks to about
        // 0.003 rad, below what the board's resolution and noise leave over UDP (about
        // 0.007 rad), where a ratio of the two says nothing about the path.
        let bound = (1.5 * rs).max(0.02);
        assert!(
            ru <= bound,
            "{what}: RMS over UDP {ru} > {bound} (simulated {rs})"
        );
    }
    let final_err = (f(&udp.1, "final_theta") - std::f64::consts::PI).abs();
    assert!(
        final_err < 0.1,
        "swing-up over UDP ends {final_err} rad from pi"
    );
    assert!(f(&udp.1, "hold_max_abs_error") < 0.1, "{}", udp.1);
}

/// One fault, injected by the emulator's flags during a 2 Hz swing in real time: the log's
/// safety invariants hold, the bridge counted what it saw, and the bridge is active again
/// after clear_fault and activate. With `latches`, the fault latches in the bridge and the
/// swing's goal ends aborted, naming it, never as a success; without, the swing succeeds
/// and nothing latched.
fn survives(domain: u16, flags: &[&str], latches: bool, check: impl Fn(&Value, &[Value])) {
    let mut setup = Setup::new(domain);
    setup.emulator = flags.iter().map(|s| s.to_string()).collect();
    // Real time on a 2-core VM that stalls: a dead link is 0.25 s without a valid packet.
    setup.bridge = vec!["safety.sensor_timeout:=0.25".into()];
    let mut rig = Rig::start(setup);
    let start = rig.wait_state("active", Duration::from_secs(20));
    assert_eq!(start["state"]["label"], "active", "{start}");
    let r = rig.request(&["swing", "--freq", "2", "--duration", "4"]);
    if latches {
        assert_eq!(r["success"], false, "a latched fault during the goal: {r}");
        let m = r["message"].as_str().unwrap_or("");
        assert!(
            m.contains("stopped applying commands") || m.contains("does not apply commands"),
            "the result does not name the bridge's fault: {r}"
        );
    } else {
        assert_eq!(r["success"], true, "{r}");
    }
    // Past the last scheduled fault (the emulator's clock started before the request).
    std::thread::sleep(Duration::from_millis(1000));
    rig.reactivate();
    let stats = rig.stop_nodes();
    let rows = rig.stop_emulator();
    check_log(&rows, 0.6, 300.0, 3);
    if latches {
        assert!(stats["faults_latched"].as_u64().unwrap() >= 1, "{stats}");
    } else {
        assert_eq!(stats["faults_latched"], 0, "{stats}");
    }
    check(&stats, &rows);
}

fn link(stats: &Value, k: &str) -> u64 {
    stats["link"][k].as_u64().unwrap_or(0)
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_five_percent_packet_loss_does_not_fault_the_arm() {
    survives(53, &["--loss", "0.05"], false, |stats, rows| {
        assert!(link(stats, "lost") > 10, "{stats}");
        let dropped = rows.last().unwrap()["link"]["dropped_in"].as_u64().unwrap();
        assert!(dropped > 10, "the emulator dropped {dropped} commands");
    });
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_a_stall_longer_than_the_watchdog_latches_a_fault_and_aborts_the_goal() {
    survives(
        54,
        &["--stall-every", "1", "--stall-ms", "60"],
        true,
        |_, rows| {
            let stalled = rows.last().unwrap()["link"]["stalled_periods"]
                .as_u64()
                .unwrap();
            assert!(stalled >= 15, "{stalled} stalled periods");
            // A 60 ms stall is longer than the board's 40 ms watchdog: it trips.
            let trips = rows.last().unwrap()["board"]["watchdog_trips"]
                .as_u64()
                .unwrap();
            assert!(trips >= 1, "no watchdog trip");
        },
    );
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_duplicates_reordering_and_corrupted_packets() {
    survives(
        55,
        &[
            "--duplicate",
            "0.05",
            "--reorder",
            "0.05",
            "--corrupt",
            "0.05",
        ],
        false,
        |stats, _| {
            assert!(link(stats, "duplicates") > 10, "{stats}");
            assert!(link(stats, "out_of_order") > 10, "{stats}");
            assert!(link(stats, "bad_crc") > 10, "{stats}");
        },
    );
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_wrong_protocol_version_and_board_reboot() {
    survives(
        56,
        &[
            "--bad-version-at",
            "3",
            "--bad-version-for",
            "0.5",
            "--reboot-at",
            "6",
        ],
        true,
        |stats, _| {
            assert!(link(stats, "bad_version") > 50, "{stats}");
            assert_eq!(link(stats, "reboots"), 1, "{stats}");
            assert!(stats["faults_latched"].as_u64().unwrap() >= 1, "{stats}");
        },
    );
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_emulator_killed_and_restarted() {
    let mut setup = Setup::new(57);
    setup.bridge = vec!["safety.sensor_timeout:=0.25".into()];
    let mut rig = Rig::start(setup);
    assert_eq!(
        rig.wait_state("active", Duration::from_secs(20))["state"]["label"],
        "active"
    );
    std::thread::sleep(Duration::from_secs(1));
    rig.kill_emulator();
    let s = rig.wait_state("inactive", Duration::from_secs(5));
    assert_eq!(
        s["state"]["label"], "inactive",
        "a dead board must deactivate: {s}"
    );
    rig.start_emulator();
    // The restarted board learns the bridge's address from its keep-alive.
    std::thread::sleep(Duration::from_secs(2));
    let before = read_log(&rig.emulator_log());
    rig.reactivate();
    let r = rig.request(&["swing", "--freq", "2", "--duration", "3"]);
    assert_eq!(r["success"], true, "{r}");
    let stats = rig.stop_nodes();
    let rows = rig.stop_emulator();
    // Until reactivated, the new board was never driven.
    let undriven = before.iter().all(|r| r["enable"].as_u64() == Some(0));
    assert!(
        before.len() > 100 && undriven,
        "{} rows before reactivation",
        before.len()
    );
    let driven = check_log(&rows, 0.6, 300.0, 3);
    assert!(
        driven > 500,
        "driven {driven} periods after the restart; {stats}"
    );
    assert_eq!(stats["faults_latched"], 1, "{stats}");
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_estop_mid_swing_vents_within_one_period_and_latches_until_cleared() {
    let mut setup = Setup::new(58);
    setup.bridge = vec!["safety.sensor_timeout:=0.25".into()];
    let mut rig = Rig::start(setup);
    assert_eq!(
        rig.wait_state("active", Duration::from_secs(20))["state"]["label"],
        "active"
    );
    let mut req = ros(env!("CARGO_BIN_EXE_pe_request"), 58)
        .args([
            "swing",
            "--freq",
            "2",
            "--duration",
            "6",
            "--json",
            "--timeout",
            "60",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Mid-swing: the plan runs for 6 s from about 1 s after the request.
    std::thread::sleep(Duration::from_secs(4));
    signal(rig.emulator.as_ref().unwrap(), libc::SIGUSR1);
    let s = rig.wait_state("inactive", Duration::from_secs(5));
    assert_eq!(s["state"]["label"], "inactive", "{s}");
    let refused = rig.lifecycle(&["clear-fault"]);
    assert_eq!(
        refused["success"], false,
        "cleared while pressed: {refused}"
    );
    assert!(
        refused["message"].as_str().unwrap_or("").contains("e-stop"),
        "{refused}"
    );
    let again = rig.lifecycle(&["set", "activate"]);
    assert_eq!(again["state"]["label"], "inactive", "{again}");
    signal(rig.emulator.as_ref().unwrap(), libc::SIGUSR2);
    std::thread::sleep(Duration::from_millis(500));
    rig.reactivate();
    let _ = req.wait();
    rig.stop_nodes();
    let rows = rig.stop_emulator();
    check_log(&rows, 0.6, 300.0, 3);
    let pressed = rows
        .iter()
        .position(|r| r["inputs"].as_u64().unwrap_or(0) & 1 != 0)
        .expect("the e-stop shows in the log");
    assert!(
        rows[..pressed]
            .iter()
            .rev()
            .take(50)
            .any(|r| r["enable"] != 0),
        "the arm was not being driven when the e-stop was pressed"
    );
    let r = &rows[pressed];
    assert!(
        r["enable"] == 0 && f(r, "regulator_mpa") == 0.0 && f(r, "motor_nm").abs() < 0.05,
        "not vented in the period the e-stop was seen: {r}"
    );
}

/// Sets parameters of a node through its parameter service (as `ros2 param set`).
fn set_parameters(domain: u16, node: &str, values: &[(&str, f64)]) -> Vec<(bool, String)> {
    use pe_hybrid_nodes::ros::params::NoParams;
    use pe_hybrid_nodes::ros::{args::RosArgs, RosNode};
    use ros2_client::parameters::raw;
    use ros2_client::rcl_interfaces::*;
    use ros2_client::ServiceTypeName;
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let env = common::loopback_env(domain, None);
        let mut rn =
            RosNode::<NoParams>::start_in("param_client", "/", &RosArgs::default(), env).unwrap();
        let set = rn
            .client::<SetParametersRequest, SetParametersResponse>(
                &format!("{node}/set_parameters"),
                &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            )
            .unwrap();
        rn.spin().unwrap();
        tokio::time::timeout(Duration::from_secs(20), set.wait_for_service(&rn.node))
            .await
            .expect("set_parameters service");
        let req = SetParametersRequest {
            parameter: values
                .iter()
                .map(|(name, v)| raw::Parameter {
                    name: name.to_string(),
                    value: raw::ParameterValue {
                        ptype: 3,
                        boolean_value: false,
                        int_value: 0,
                        double_value: *v,
                        string_value: String::new(),
                        byte_array: vec![],
                        bool_array: vec![],
                        int_array: vec![],
                        double_array: vec![],
                        string_array: vec![],
                    },
                })
                .collect(),
        };
        // Setting twice is harmless: resend on silence.
        for _ in 0..10 {
            let id = set.async_send_request(req.clone()).await.unwrap();
            if let Ok(Ok(a)) =
                tokio::time::timeout(Duration::from_secs(2), set.async_receive_response(id)).await
            {
                return a
                    .results
                    .into_iter()
                    .map(|r| (r.successful, r.reason))
                    .collect();
            }
        }
        panic!("no reply from {node}/set_parameters");
    })
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_limits_set_at_run_time_clamp_what_is_applied() {
    let mut setup = Setup::new(59);
    // Real time: the range changes while the swing runs.
    setup.bridge = vec!["safety.sensor_timeout:=0.25".into()];
    let mut rig = Rig::start(setup);
    assert_eq!(
        rig.wait_state("active", Duration::from_secs(20))["state"]["label"],
        "active"
    );
    // The 4 Hz swing asks for up to about 230 N m and 0.4 MPa, and reaches 0.87 rad.
    let r = set_parameters(
        59,
        "/pe_arm/plant_bridge",
        &[
            ("safety.motor_torque_limit", 60.0),
            ("safety.pressure_max", 0.3),
            ("safety.angle_max", 0.8),
        ],
    );
    assert!(r.iter().all(|(ok, _)| *ok), "{r:?}");
    // A key that cannot change while running is refused, naming it.
    let r = set_parameters(59, "/pe_arm/plant_bridge", &[("rate", 100.0)]);
    assert!(!r[0].0 && r[0].1.contains("rate"), "{r:?}");
    // The planner keeps its tasks inside the range the bridge announces: refused by name.
    let refused = rig.request(&["swing", "--freq", "4", "--duration", "4"]);
    assert_eq!(refused["success"], false, "{refused}");
    let m = refused["message"].as_str().unwrap_or("");
    assert!(m.contains("leaves") && m.contains("angle_max"), "{refused}");
    // Planned inside the full range; then, while it runs, the range shrinks under it (with
    // no fault past it, to see the rule beyond its end act on every command).
    let r = set_parameters(59, "/pe_arm/plant_bridge", &[("safety.angle_max", 3.4)]);
    assert!(r[0].0, "{r:?}");
    let (swing, changed_at) = std::thread::scope(|scope| {
        let run = scope.spawn(|| rig.request(&["swing", "--freq", "4", "--duration", "4"]));
        // Into the task: the lead-in takes 2.3 s after the solve.
        std::thread::sleep(Duration::from_secs(4));
        let r = set_parameters(
            59,
            "/pe_arm/plant_bridge",
            &[
                ("safety.angle_max", 0.8),
                ("safety.range_fault_margin", 1.0),
            ],
        );
        assert!(r.iter().all(|(ok, _)| *ok), "{r:?}");
        // On the emulator's clock, with a period of margin for the bridge to take it.
        let at = rig.emulator_started.unwrap().elapsed().as_secs_f64() + 0.01;
        (run.join().unwrap(), at)
    });
    assert!(swing["plan_id"].as_u64().unwrap_or(0) != 0, "{swing}");
    rig.stop_nodes();
    let rows = rig.stop_emulator();
    let driven = check_log(&rows, 0.3, 60.0, 3);
    assert!(driven > 900, "driven {driven} periods");
    let at_limit = rows
        .iter()
        .filter(|r| f(r, "motor_nm").abs() > 59.0)
        .count();
    assert!(
        at_limit > 10,
        "the torque limit never bound ({at_limit} periods)"
    );
    // Above angle_max the PAM is vented and the motor only pushes down: judged on the angle
    // of the sensor packet each command answers (a period before it is applied), with the
    // encoder's resolution as margin.
    let theta_at: std::collections::HashMap<u64, f64> = rows
        .iter()
        .filter_map(|r| Some((r["sequence"].as_u64()?, f(r, "theta"))))
        .collect();
    let above: Vec<&Value> = rows
        .iter()
        .filter(|r| r["enable"] != 0 && f(r, "t") > changed_at)
        .filter(|r| {
            r["answers"]
                .as_u64()
                .and_then(|a| theta_at.get(&a))
                .is_some_and(|t| *t > 0.8 + 1e-3)
        })
        .collect();
    assert!(!above.is_empty(), "the arm never went above angle_max");
    for r in above {
        assert!(
            f(r, "regulator_mpa") == 0.0 && f(r, "motor_nm") <= 0.05,
            "above angle_max: {r}"
        );
    }
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_a_controller_gain_set_at_run_time_changes_the_commands() {
    let mut setup = Setup::new(60);
    setup.lockstep = true;
    let mut rig = Rig::start(setup);
    assert_eq!(
        rig.wait_state("active", Duration::from_secs(20))["state"]["label"],
        "active"
    );
    let r = set_parameters(
        60,
        "/pe_arm/motor_stabilizer",
        &[("motor.motor_limit", 25.0)],
    );
    assert!(r[0].0, "{r:?}");
    let r = set_parameters(60, "/pe_arm/motor_stabilizer", &[("period", 0.002)]);
    assert!(!r[0].0 && r[0].1.contains("period"), "{r:?}");
    let swing = rig.request(&["swing", "--freq", "2", "--duration", "3"]);
    assert_eq!(swing["success"], true, "{swing}");
    rig.stop_nodes();
    let rows = rig.stop_emulator();
    // The bridge allows 300 N m: only the stabilizer's new limit holds the torque to 25.
    let driven = check_log(&rows, 0.6, 25.0, 3);
    assert!(driven > 600, "driven {driven} periods");
    assert!(
        rows.iter().any(|r| f(r, "motor_nm").abs() > 24.0),
        "the torque never reached the new limit"
    );
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_nothing_is_applied_before_activate() {
    let mut setup = Setup::new(61);
    setup.lockstep = true;
    setup.plant_file = "plant_hardware.yaml";
    // SCHED_FIFO (which plant_hardware.yaml asks for) on a loop that never sleeps, as a
    // lockstep run's, starves the DDS threads of a 2-core machine.
    setup.bridge = vec!["realtime.thread_priority:=0".into()];
    let mut rig = Rig::start(setup);
    let s = rig.wait_state("unconfigured", Duration::from_secs(20));
    assert_eq!(s["state"]["label"], "unconfigured", "{s}");
    // While the bridge does not apply commands, a goal is refused, naming the bridge; the
    // controllers still command (safely), and the board gets nothing but enables off.
    let swing = rig.request(&["swing", "--freq", "2", "--duration", "2"]);
    assert_eq!(swing["success"], false, "{swing}");
    assert!(
        swing["message"]
            .as_str()
            .unwrap_or("")
            .contains("the plant bridge does not apply commands"),
        "{swing}"
    );
    std::thread::sleep(Duration::from_secs(2));
    let before = read_log(&rig.emulator_log());
    for t in ["configure", "activate"] {
        let r = rig.lifecycle(&["set", t]);
        assert_eq!(r["success"], true, "{t}: {r}");
    }
    let swing = rig.request(&["swing", "--freq", "2", "--duration", "2"]);
    assert_eq!(swing["success"], true, "{swing}");
    rig.stop_nodes();
    let rows = rig.stop_emulator();
    assert!(
        before.len() > 400,
        "{} rows before activation",
        before.len()
    );
    for r in &before {
        assert!(
            r["enable"] == 0 && f(r, "regulator_mpa") == 0.0,
            "applied before activation: {r}"
        );
    }
    let driven = check_log(&rows, 0.6, 300.0, 3);
    assert!(driven > 400, "driven {driven} periods after activation");
}

#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_random_truncated_and_oversized_datagrams_never_crash_the_bridge_and_are_counted() {
    let mut setup = Setup::new(62);
    let bridge_port = 7600;
    setup.bridge = vec![
        format!("board.bind:=127.0.0.1:{bridge_port}"),
        "safety.sensor_timeout:=0.25".into(),
    ];
    let mut rig = Rig::start(setup);
    assert_eq!(
        rig.wait_state("active", Duration::from_secs(20))["state"]["label"],
        "active"
    );
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut sent = 0u64;
    for i in 0..3000usize {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let len = match i % 3 {
            0 => (x % 44) as usize,            // truncated
            1 => 44,                           // right size, random bytes
            _ => 1000 + (x % 60_000) as usize, // oversized
        };
        let bytes: Vec<u8> = (0..len).map(|j| (x >> (j % 56)) as u8 ^ j as u8).collect();
        if sock.send_to(&bytes, ("127.0.0.1", bridge_port)).is_ok() {
            sent += 1;
        }
        // Paced so that the kernel's receive buffer does not overflow (the loss would be
        // the kernel's, not the bridge's).
        std::thread::sleep(Duration::from_micros(if len > 1000 { 2000 } else { 200 }));
    }
    std::thread::sleep(Duration::from_millis(500));
    let s = rig.lifecycle(&["get"]);
    assert_eq!(s["state"]["label"], "active", "garbage deactivated it: {s}");
    let stats = rig.stop_nodes();
    assert!(
        link(&stats, "foreign") >= sent * 99 / 100,
        "counted {} of {sent} datagrams: {stats}",
        link(&stats, "foreign")
    );
    assert_eq!(stats["faults_latched"], 0, "{stats}");
}

/// What the bridge published, from a recorded bag: the joint states as (stamp [ns], angle,
/// effort), and the PAM states' torque by stamp.
struct Published {
    states: Vec<(i64, f64, f64)>,
    pam: std::collections::HashMap<i64, f64>,
}

fn published_torques(bag: &Path) -> Published {
    use pe_hybrid_msgs::{JointState, PamState};
    use pe_hybrid_nodes::bag::codec::{self, Kind};
    let mut reader = pe_hybrid_nodes::bag::BagReader::open(bag).expect("the bag opens");
    let (mut states, mut pam) = (vec![], std::collections::HashMap::new());
    reader
        .for_each(
            |topics, m| match Kind::from_type_name(&topics[m.topic].type_name) {
                Some(Kind::JointState) => {
                    let js: JointState = codec::decode(&m.data).unwrap();
                    states.push((js.header.stamp.to_nanos(), js.position[0], js.effort[0]));
                }
                Some(Kind::PamState) => {
                    let p: PamState = codec::decode(&m.data).unwrap();
                    pam.insert(p.header.stamp.to_nanos(), p.torque);
                }
                _ => {}
            },
        )
        .unwrap();
    Published { states, pam }
}

/// What the bridge publishes is what the emulated arm receives: step by step, the PAM torque
/// (`PamState.torque`, from the load cell) against the torque the emulator's wire delivers,
/// and `JointState.effort` against that plus the motor torque the joint received, within the
/// A/D's half count. The run drives the PAM against eq. 11's limit (the excitation on an arm
/// whose PAM is not the model's, then the swing-up, whose PAM pulls at the limit and then
/// past theta_max). A load cell that read the muscle's force beyond what the wire can carry
/// would differ here by tens of N m.
#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_the_published_torques_are_what_the_arm_receives() {
    let mut setup = Setup::new(63);
    setup.lockstep = true;
    setup.record = true;
    setup.emulator = vec!["--model".into(), params("arms/mismatched.yaml")];
    let mut rig = Rig::start(setup);
    let excite = rig.request(&["excite", "--duration", "20"]);
    assert_eq!(excite["success"], true, "{excite}");
    let up = rig.request(&["swing-up"]);
    assert_eq!(up["success"], true, "{up}");
    rig.stop_nodes();
    let rows = rig.stop_emulator();
    let Published { states, pam } = published_torques(&rig.bag());
    assert!(states.len() > 3000, "only {} joint states", states.len());
    // The stamps count from the bridge's first packet; find the board time of stamp 0 by
    // matching the angles (the encoder's count against the true angle).
    let by_time: std::collections::HashMap<i64, &Value> = rows
        .iter()
        .map(|r| (r["board_time_us"].as_i64().unwrap(), r))
        .collect();
    let count = std::f64::consts::TAU / 20000.0;
    let offset = (0..2000i64)
        .map(|k| k * 4000)
        .find(|off| {
            states.iter().take(500).all(|&(t, theta, _)| {
                by_time
                    .get(&(t / 1000 + off))
                    .is_some_and(|r| (f(r, "theta") - theta).abs() <= count)
            })
        })
        .expect("the bag's angles match the emulator's at one offset");
    let half_count = 0.5 * 0.2 * 0.025 + 1e-9; // load cell: 0.2 N a count, r = 0.025 m
    let truth = pe_hybrid::model::ModelParams::from_yaml(
        &std::fs::read_to_string(params("arms/mismatched.yaml")).unwrap(),
    )
    .unwrap();
    let limits = pe_hybrid::model::TorqueLimits::new(&truth.limits);
    let map = pe_hybrid::model::PamMap::new(&truth.pam);
    let (mut checked, mut at_limit, mut worst_pam, mut worst_effort) = (0, 0, 0.0f64, 0.0f64);
    for &(t, _, effort) in &states {
        let Some(r) = by_time.get(&(t / 1000 + offset)) else {
            continue;
        };
        let Some(&torque) = pam.get(&t) else { continue };
        let (true_pam, motor) = (f(r, "pam_torque_nm"), f(r, "motor_applied_nm"));
        worst_pam = worst_pam.max((torque - true_pam).abs());
        worst_effort = worst_effort.max((effort - (true_pam + motor)).abs());
        // Where the muscle's force map would pull more than eq. 11 lets the wire carry
        // (or anything at all past theta_max, where the wire is slack).
        let (theta, pressure) = (f(r, "theta"), f(r, "pressure"));
        let limit = limits.saturate(f64::INFINITY, theta).value;
        if map.torque_at(pressure, theta).value > limit + 1.0 {
            at_limit += 1;
        }
        checked += 1;
    }
    eprintln!(
        "{checked} steps ({at_limit} with the PAM at eq. 11's limit): |PamState.torque - \
         delivered| <= {worst_pam:.5} N m, |effort - (delivered + motor)| <= {worst_effort:.5} N m"
    );
    assert!(
        checked as f64 > 0.95 * states.len() as f64,
        "only {checked} steps joined"
    );
    assert!(
        at_limit > 25,
        "the PAM reached its limit in only {at_limit} steps"
    );
    assert!(worst_pam <= half_count, "PAM torque off by {worst_pam} N m");
    assert!(
        worst_effort <= half_count,
        "effort off by {worst_effort} N m"
    );

    // The equation of motion fitted to these torques explains the motion, with the arm's
    // true parameters.
    let out = rig.dir.path().join("identified.yaml");
    let run = Command::new(env!("CARGO_BIN_EXE_pe_identify"))
        .arg(rig.bag())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{log}");
    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(rig.dir.path().join("identified.yaml.report.json")).unwrap(),
    )
    .unwrap();
    let arm = &report["arm"];
    let t = truth;
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    eprintln!(
        "equation of motion: R^2 {:.5}, I {:.4}, mu {:.4}, m g l {:.3} (true {}, {}, {:.3})",
        f(arm, "explained"),
        f(arm, "inertia"),
        f(arm, "friction"),
        f(arm, "mgl"),
        t.arm.inertia,
        t.arm.friction,
        t.mgl()
    );
    assert!(f(arm, "explained") >= 0.99, "{log}");
    assert!(rel(f(arm, "inertia"), t.arm.inertia) <= 0.03, "{log}");
    assert!(rel(f(arm, "friction"), t.arm.friction) <= 0.03, "{log}");
    assert!(rel(f(arm, "mgl"), t.mgl()) <= 0.03, "{log}");
}

/// A lab's identification, over the hardware path: `pe_request excite` on an arm that is
/// not the model (params/arms/mismatched.yaml inside the emulator), recorded, with the
/// board's A/D noise and quantization and a 2 ms transport delay; then `pe_identify` on the
/// bag. The equation of motion fitted to the bridge's torques explains the motion (R^2 at
/// least 0.99), and every estimate is within what the simulated path meets.
#[test]
#[ignore = "starts DDS participants and UDP sockets: run in a loopback-only network namespace (tests/run_all.sh)"]
fn udp_path_an_excitation_run_identifies_an_arm_that_is_not_the_model() {
    let mut setup = Setup::new(64);
    setup.lockstep = true;
    setup.record = true;
    setup.emulator = [
        "--model",
        &params("arms/mismatched.yaml"),
        "--adc-noise",
        "2",
        "--delay-ms",
        "2",
    ]
    .map(String::from)
    .to_vec();
    let mut rig = Rig::start(setup);
    let excite = rig.request(&["excite", "--duration", "40"]);
    assert_eq!(excite["success"], true, "{excite}");
    rig.stop_nodes();
    rig.stop_emulator();
    let out = rig.dir.path().join("identified.yaml");
    let run = Command::new(env!("CARGO_BIN_EXE_pe_identify"))
        .arg(rig.bag())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&run.stderr);
    eprintln!("{log}");
    assert!(run.status.success(), "{log}");
    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(rig.dir.path().join("identified.yaml.report.json")).unwrap(),
    )
    .unwrap();
    let explained = f(&report["arm"], "explained");
    assert!(explained >= 0.99, "R^2 {explained}: {log}");
    let m = pe_hybrid::model::ModelParams::from_yaml(&std::fs::read_to_string(&out).unwrap())
        .expect("the identified model loads");
    let t = pe_hybrid::model::ModelParams::from_yaml(
        &std::fs::read_to_string(params("arms/mismatched.yaml")).unwrap(),
    )
    .unwrap();
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(rel(m.arm.inertia, t.arm.inertia) <= 0.03, "{log}");
    assert!(rel(m.mgl(), t.mgl()) <= 0.03, "{log}");
    assert!(rel(m.arm.friction, t.arm.friction) <= 0.15, "{log}");
    assert!(rel(m.pam.force_scale, t.pam.force_scale) <= 0.05, "{log}");
    assert!(
        rel(m.valve.time_constant, t.valve.time_constant) <= 0.05,
        "{log}"
    );
    assert!((m.pam.laxity - t.pam.laxity).abs() <= 0.001, "{log}");
}
