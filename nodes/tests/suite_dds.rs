//! The node suite over DDS, end to end. Every DDS participant here must stay on loopback:
//! these tests are ignored by a plain `cargo test` and run by `tests/run_all.sh`, which puts
//! the test process (and so every node it starts) in a private network namespace with only
//! `lo`; each node is also told ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, and each test uses
//! its own ROS_DOMAIN_ID.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

mod common;
use common::suite::{request, Suite};
use common::{params, ros_command as command};

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn lockstep_swing_tracks_and_swing_up_is_held_at_the_top() {
    let _suite = Suite::start(
        31,
        true,
        &[
            "plant_bridge",
            "pam_converter",
            "motor_stabilizer",
            "planner",
        ],
    );
    let r = request(31, &["swing", "--freq", "2"]);
    assert_eq!(r["success"], true, "{r}");
    assert_eq!(r["samples"], 2500, "{r}");
    let rms = r["rms_error"].as_f64().unwrap();
    assert!(rms < 0.05, "closed-loop RMS tracking error {rms} rad");
    let (pmin, pmax) = (
        r["pressure_min"].as_f64().unwrap(),
        r["pressure_max"].as_f64().unwrap(),
    );
    assert!(
        pmin >= 0.0 && pmax <= 0.6,
        "pressure commands outside the regulator range: [{pmin}, {pmax}]"
    );
    // Every step of the plan (its lead-in, the task and its end) got a pressure command.
    assert_eq!(r["pressure_commands"], r["n_steps"], "{r}");
    assert!(
        r["n_steps"].as_u64().unwrap() > 2500,
        "no lead-in or end: {r}"
    );
    // From the hanging arm: a gentle lead-in, and at rest, hanging, after the end.
    assert!(r["lead_in_max_motor"].as_f64().unwrap() <= 30.0, "{r}");
    assert!(r["end_max_motor"].as_f64().unwrap() <= 30.0, "{r}");
    assert!(r["after_max_speed"].as_f64().unwrap() < 0.05, "{r}");

    let r = request(31, &["swing-up"]);
    assert_eq!(r["success"], true, "{r}");
    let theta = r["final_theta"].as_f64().unwrap();
    assert!(
        (theta - std::f64::consts::PI).abs() < 0.1,
        "final angle {theta}"
    );
    assert!(r["hold_seconds"].as_f64().unwrap() >= 1.9, "{r}");
    let hold = r["hold_max_abs_error"].as_f64().unwrap();
    assert!(
        hold < 0.1,
        "the LQR let the arm drift {hold} rad from the top"
    );
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn pe_request_cancels_a_swing_and_the_planner_brings_the_arm_to_rest() {
    let _suite = Suite::start(
        43,
        true,
        &[
            "plant_bridge",
            "pam_converter",
            "motor_stabilizer",
            "planner",
        ],
    );
    // Canceled 4 s into the plan: in the 2 Hz swing's task (its lead-in is about 2.3 s).
    let r = request(43, &["swing", "--freq", "2", "--cancel-after", "4"]);
    assert_eq!(r["end_reason"], "canceled", "{r}");
    assert_eq!(r["success"], true, "a cancel asked for is a success: {r}");
    let stop = r["stop_plan_id"].as_u64().unwrap();
    assert!(stop > r["plan_id"].as_u64().unwrap(), "{r}");
    assert!(
        r["message"]
            .as_str()
            .unwrap()
            .contains(&format!("plan {stop}")),
        "{r}"
    );
    // The task was scored until the cut: about 1.7 s of it, well tracked.
    let samples = r["samples"].as_u64().unwrap();
    assert!((300..600).contains(&samples), "{r}");
    assert!(r["rms_error"].as_f64().unwrap() < 0.05, "{r}");
    // Another request after it is served as usual (the planner is idle again).
    let r = request(43, &["swing", "--freq", "2", "--duration", "1"]);
    assert_eq!(r["end_reason"], "completed", "{r}");
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn bad_requests_are_refused_by_field_and_the_planner_keeps_serving() {
    let _suite = Suite::start(32, false, &["planner"]);
    for (args, field) in [
        (vec!["swing", "--freq", "-1"], "frequency"),
        (vec!["swing", "--freq", "NaN"], "frequency"),
        (
            vec!["swing", "--freq", "2", "--duration", "100"],
            "duration",
        ),
        (
            vec!["swing", "--freq", "2", "--preset", "paper-swing-up"],
            "preset",
        ),
        (vec!["swing-up", "--target-angle", "inf"], "target_angle"),
        (
            vec!["swing", "--freq", "2", "--mpc"],
            "`mpc` = true needs `execute`",
        ),
    ] {
        let mut a = args.clone();
        a.push("--no-execute");
        let r = request(32, &a);
        assert_eq!(r["success"], false, "{args:?}: {r}");
        assert!(
            r["message"].as_str().unwrap().contains(field),
            "{args:?}: {r}"
        );
    }
    let r = request(32, &["swing", "--freq", "2", "--no-execute"]);
    assert_eq!(r["success"], true, "{r}");
    assert_eq!(r["n_steps"], 2500);
    // execute without an arm: refused, naming the missing input.
    let r = request(32, &["swing", "--freq", "2", "--no-settle"]);
    assert_eq!(r["success"], false, "{r}");
    assert!(
        r["message"].as_str().unwrap().contains("joint state"),
        "{r}"
    );
}

/// A child process killed when dropped (a failed assertion leaves nothing running).
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Collects pe_watch's JSON lines in the background.
fn watch(domain: u16) -> (Reaped, mpsc::Receiver<Value>) {
    let mut child = command(env!("CARGO_BIN_EXE_pe_watch"), domain)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str::<Value>(&line) {
                let _ = tx.send(v);
            }
        }
    });
    (Reaped(child), rx)
}

fn wait_for(
    rx: &mpsc::Receiver<Value>,
    within: Duration,
    what: &str,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    seen_within(rx, within, pred)
        .unwrap_or_else(|| panic!("no diagnostic `{what}` within {within:?}"))
}

/// The first diagnostic `pred` accepts within `within`, if one comes.
fn seen_within(
    rx: &mpsc::Receiver<Value>,
    within: Duration,
    pred: impl Fn(&Value) -> bool,
) -> Option<Value> {
    let end = Instant::now() + within;
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        if let Ok(v) = rx.recv_timeout(left) {
            if pred(&v) {
                return Some(v);
            }
        }
    }
    None
}

/// As [`wait_for`], but a failure shows the last lines of every node's log in `logs`.
fn wait_for_logged(
    rx: &mpsc::Receiver<Value>,
    within: Duration,
    what: &str,
    logs: &std::path::Path,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    seen_within(rx, within, pred).unwrap_or_else(|| {
        let mut text = String::new();
        for e in std::fs::read_dir(logs).into_iter().flatten().flatten() {
            let log = std::fs::read_to_string(e.path()).unwrap_or_default();
            let lines: Vec<&str> = log.lines().collect();
            text += &format!(
                "--- {}\n{}\n",
                e.path().display(),
                lines[lines.len().saturating_sub(15)..].join("\n")
            );
        }
        panic!("no diagnostic `{what}` within {within:?}; the nodes' logs:\n{text}")
    })
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn a_killed_controller_makes_the_arm_go_safe_and_the_loop_resumes_after_restart() {
    let logs = tempfile::tempdir().unwrap();
    let mut suite = Suite::start_logged(33, false, logs.path());
    for n in ["plant_bridge", "pam_converter", "motor_stabilizer"] {
        suite.spawn(n);
    }
    let (watcher, rx) = watch(33);
    let plant = |v: &Value, msg: &str| {
        v["name"] == "/pe_arm/plant_bridge"
            && v["message"].as_str().is_some_and(|m| m.contains(msg))
    };
    wait_for(&rx, Duration::from_secs(20), "plant running", |v| {
        plant(v, "running")
    });
    suite.kill("motor_stabilizer");
    wait_for(&rx, Duration::from_secs(10), "motor commands stale", |v| {
        plant(v, "motor commands stale: PAM vented, motor off")
    });
    suite.spawn("motor_stabilizer");
    wait_for(&rx, Duration::from_secs(20), "plant running again", |v| {
        plant(v, "running")
    });
    // And the other way round: the plant goes away, the controllers go safe and say so.
    suite.kill("plant_bridge");
    wait_for_logged(
        &rx,
        Duration::from_secs(10),
        "converter blind",
        logs.path(),
        |v| {
            v["name"] == "/pe_arm/pam_converter"
                && v["message"]
                    .as_str()
                    .is_some_and(|m| m.contains("no joint state"))
        },
    );
    suite.spawn("plant_bridge");
    // A fresh watcher: a subscriber that had matched the killed bridge's participant does
    // not always match its successor's /diagnostics writer (rustdds; docs/known-limits.md).
    drop(watcher);
    let (_watcher, rx) = watch(33);
    wait_for(
        &rx,
        Duration::from_secs(20),
        "plant running after restart",
        |v| plant(v, "running"),
    );
}

#[test]
fn bad_parameters_stop_a_node_at_start_up_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.yaml");
    std::fs::write(
        &bad,
        "/pe_arm/pam_converter:\n  ros__parameters:\n    pi:\n      kq: 1.0\n",
    )
    .unwrap();
    let cases: Vec<(&str, Vec<String>, &str)> = vec![
        (
            "pam_converter",
            vec!["--params-file".into(), bad.display().to_string()],
            "pi.kq",
        ),
        (
            "planner",
            vec!["-p".into(), "max_duration:=-5.0".into()],
            "max_duration",
        ),
        (
            "plant_bridge",
            vec!["-p".into(), "rate:=0.0".into()],
            "rate",
        ),
        (
            "motor_stabilizer",
            vec!["-p".into(), "motor.motor_limit:=nan".into()],
            "motor.motor_limit",
        ),
        (
            "planner",
            vec!["-p".into(), "swing_preset:=paper-swing-up".into()],
            "swing_preset",
        ),
        (
            "plant_bridge",
            vec!["-p".into(), "lockstep:=maybe".into()],
            "lockstep",
        ),
    ];
    for (node, args, key) in cases {
        // Domain 34: a node that wrongly got as far as DDS would stay on loopback anyway.
        let out = command(Suite::exe(node), 34)
            .arg("--ros-args")
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{node} {args:?}: {stderr}");
        assert!(
            stderr.contains(key),
            "{node} {args:?}: `{stderr}` does not name {key}"
        );
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    }
}

use pe_hybrid_nodes::ros::params::NoParams;

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn nan_and_out_of_range_inputs_are_rejected_with_a_diagnostic_never_applied() {
    use futures::StreamExt;
    use pe_hybrid_msgs::*;
    use pe_hybrid_nodes::ros::{args::RosArgs, qos, RosNode};
    let _suite = Suite::start(35, false, &["plant_bridge", "pam_converter"]);
    // This test's own participant, on the same domain and on loopback only.
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let mut rn = RosNode::<NoParams>::start_in("bad_input", "/pe_arm", &RosArgs::default(), common::loopback_env(35, None)).unwrap();
        let pcmd = rn.publisher::<PressureCommand>("pam/pressure_command", qos::reliable(10)).unwrap();
        let mcmd = rn.publisher::<MotorCommand>("motor/torque_command", qos::reliable(10)).unwrap();
        let js = rn.publisher::<JointState>("/pe_arm/bad/joint_states", qos::reliable(10)).unwrap();
        let diag = rn.subscription::<DiagnosticArray>("/diagnostics", qos::reliable(100)).unwrap();
        let pam = rn.subscription::<PamState>("pam/state", qos::reliable(100)).unwrap();
        rn.spin().unwrap();
        let _ = js;
        let mut diags = Box::pin(diag.async_stream());
        let mut pams = Box::pin(pam.async_stream());
        let header = Header::at(ros2_client::builtin_interfaces::Time::from_nanos(0));
        let bad_p = [f64::NAN, 5.0, -1.0];
        let bad_m = [f64::NAN, 1e6];
        let mut seen_p = false;
        let mut seen_m = false;
        let mut applied_ok = true;
        let mut pam_samples = 0;
        let end = tokio::time::Instant::now() + Duration::from_secs(20);
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        let mut i = 0usize;
        while tokio::time::Instant::now() < end && !(seen_p && seen_m && pam_samples > 100) {
            tokio::select! {
                _ = tick.tick() => {
                    i += 1;
                    let _ = pcmd.publish(PressureCommand { header: header.clone(), plan_id: 1, pressure: bad_p[i % 3], feedforward: 0.0, correction: 0.0, desired_torque: 0.0, saturated: false });
                    let _ = mcmd.publish(MotorCommand { header: header.clone(), plan_id: 1, torque: bad_m[i % 2], feedforward: 0.0, feedback: 0.0, mode: 1, saturated: false });
                }
                Some(Ok((d, _))) = diags.next() => {
                    for s in d.status {
                        if s.name == "/pe_arm/plant_bridge" {
                            seen_p |= s.message.contains("rejected pressure command");
                            seen_m |= s.message.contains("rejected motor command");
                        }
                    }
                }
                Some(Ok((p, _))) = pams.next() => {
                    pam_samples += 1;
                    // Never applied: the regulator only ever sees a pressure in its range.
                    applied_ok &= p.pressure_command.is_finite() && (0.0..=0.6).contains(&p.pressure_command);
                }
            }
        }
        assert!(seen_p, "no diagnostic for the rejected pressure commands");
        assert!(seen_m, "no diagnostic for the rejected motor commands");
        assert!(pam_samples > 100, "only {pam_samples} PAM states");
        assert!(applied_ok, "a bad pressure command reached the plant");
    });
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn parameters_set_at_run_time_obey_the_same_rules() {
    use pe_hybrid_nodes::ros::{args::RosArgs, RosNode};
    use ros2_client::parameters::raw;
    use ros2_client::rcl_interfaces::*;
    use ros2_client::ServiceTypeName;
    let _suite = Suite::start(36, false, &["pam_converter"]);
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let mut rn = RosNode::<NoParams>::start_in(
            "param_client",
            "/",
            &RosArgs::default(),
            common::loopback_env(36, None),
        )
        .unwrap();
        // Parameter services follow RMW_IMPLEMENTATION, as this client does (unset: Enhanced).
        let set = rn
            .client::<SetParametersRequest, SetParametersResponse>(
                "/pe_arm/pam_converter/set_parameters",
                &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            )
            .unwrap();
        let get = rn
            .client::<GetParametersRequest, GetParametersResponse>(
                "/pe_arm/pam_converter/get_parameters",
                &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            )
            .unwrap();
        rn.spin().unwrap();
        tokio::time::timeout(Duration::from_secs(20), set.wait_for_service(&rn.node))
            .await
            .expect("set_parameters service");
        tokio::time::timeout(Duration::from_secs(20), get.wait_for_service(&rn.node))
            .await
            .expect("get_parameters service");
        let double = |v: f64| raw::ParameterValue {
            ptype: 3,
            boolean_value: false,
            int_value: 0,
            double_value: v,
            string_value: String::new(),
            byte_array: vec![],
            bool_array: vec![],
            int_array: vec![],
            double_array: vec![],
            string_array: vec![],
        };
        // A request sent as soon as the service is found can be lost: retry on silence.
        async fn call<
            Q: ros2_client::Message + Clone + 'static,
            A: ros2_client::Message + 'static,
        >(
            c: &ros2_client::Client<Q, A>,
            q: Q,
        ) -> A {
            for _ in 0..10 {
                let id = c.async_send_request(q.clone()).await.unwrap();
                if let Ok(Ok(a)) =
                    tokio::time::timeout(Duration::from_secs(2), c.async_receive_response(id)).await
                {
                    return a;
                }
            }
            panic!("no reply");
        }
        let bad = call(
            &set,
            SetParametersRequest {
                parameter: vec![raw::Parameter {
                    name: "pi.kp".into(),
                    value: double(-1.0),
                }],
            },
        )
        .await;
        assert!(!bad.results[0].successful);
        assert!(
            bad.results[0].reason.contains("pi.kp"),
            "{}",
            bad.results[0].reason
        );
        let unknown = call(
            &set,
            SetParametersRequest {
                parameter: vec![raw::Parameter {
                    name: "pi.kq".into(),
                    value: double(1.0),
                }],
            },
        )
        .await;
        assert!(!unknown.results[0].successful);
        let good = call(
            &set,
            SetParametersRequest {
                parameter: vec![raw::Parameter {
                    name: "pi.kp".into(),
                    value: double(0.002),
                }],
            },
        )
        .await;
        assert!(good.results[0].successful, "{}", good.results[0].reason);
        let now = call(
            &get,
            GetParametersRequest {
                names: vec!["pi.kp".into(), "model.arm.mass".into()],
            },
        )
        .await;
        assert_eq!(now.values[0].double_value, 0.002);
        assert_eq!(now.values[1].double_value, 4.2);
    });
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn a_node_with_another_model_than_the_plant_is_named_and_commands_only_safely() {
    let _suite = Suite::start(39, false, &["plant_bridge"]);
    let (_watcher, rx) = watch(39);
    let spawn = |exe: &str, extra: &[&str]| {
        command(exe, 39)
            .arg("--ros-args")
            .arg("--params-file")
            .arg(params("pe_arm.yaml"))
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let _pam = Reaped(spawn(
        env!("CARGO_BIN_EXE_pam_converter"),
        &["-p", "model.arm.mass:=5.0"],
    ));
    let d = wait_for(&rx, Duration::from_secs(20), "model differs", |v| {
        v["message"].as_str().is_some_and(|m| {
            m.contains("differ from the plant bridge") && m.contains("model.arm.mass")
        })
    });
    assert_eq!(d["level"], 2, "{d}");
    let _planner = Reaped(spawn(
        env!("CARGO_BIN_EXE_planner"),
        &["-p", "model.valve.time_constant:=0.5"],
    ));
    // Until the new planner has discovered the bridge it refuses for want of a joint state.
    let mut r = request(39, &["swing", "--freq", "2", "--no-settle"]);
    for _ in 0..20 {
        let m = r["message"].as_str().unwrap_or("");
        if !m.contains("no joint state") && !m.contains("not announced its model") {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
        r = request(39, &["swing", "--freq", "2", "--no-settle"]);
    }
    assert_eq!(r["success"], false, "{r}");
    let m = r["message"].as_str().unwrap_or("");
    assert!(m.contains("model.valve.time_constant"), "{r}");
}

/// Identification end to end: the suite on an arm that is not its model
/// (params/arms/mismatched.yaml, with sensor noise), `pe_request excite` from the hanging
/// arm recorded by the recorder, then `pe_identify` on the bag.
#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn an_excitation_run_through_the_suite_identifies_an_arm_that_is_not_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("excite");
    let mut suite = Suite::start(37, true, &[]);
    suite.spawn_with(
        "recorder",
        &[
            format!("output:={}", bag.display()),
            "progress_period:=60.0".into(),
        ],
    );
    std::thread::sleep(Duration::from_secs(3));
    for n in ["planner", "pam_converter", "motor_stabilizer"] {
        suite.spawn(n);
    }
    suite.spawn_with(
        "plant_bridge",
        &[
            format!("sim_model_file:={}", params("arms/mismatched.yaml")),
            "sim.noise.pressure_std:=0.002".into(),
            "sim.noise.force_std:=2.0".into(),
            "sim.noise.velocity_std:=0.01".into(),
        ],
    );
    let r = request(37, &["excite", "--duration", "30"]);
    assert_eq!(r["success"], true, "{r}");
    let max_err = r["max_abs_error"].as_f64().unwrap();
    assert!(
        max_err < 0.3,
        "the arm left the set point by {max_err} rad: {r}"
    );
    suite.interrupt("plant_bridge");
    std::thread::sleep(Duration::from_secs(1));
    for n in ["pam_converter", "motor_stabilizer", "planner"] {
        suite.interrupt(n);
    }
    std::thread::sleep(Duration::from_secs(1));
    suite.interrupt("recorder");
    let out = dir.path().join("identified.yaml");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_pe_identify"))
        .arg(&bag)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{log}");
    println!("{log}");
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
    let k = m.pam.tendon_stiffness.expect("a tendon spring found");
    assert!(rel(k, t.pam.tendon_stiffness.unwrap()) <= 0.2, "{log}");

    // The whole suite on the identified model (the bridge's suite model too), the arm still
    // the mismatched one: the 2 Hz swing from the hanging arm meets the paper's aims.
    let mut suite = Suite::start(37, true, &[]);
    let model = format!("model_file:={}", out.display());
    for n in ["planner", "pam_converter", "motor_stabilizer"] {
        suite.spawn_with(n, std::slice::from_ref(&model));
    }
    suite.spawn_with(
        "plant_bridge",
        &[
            model.clone(),
            format!("sim_model_file:={}", params("arms/mismatched.yaml")),
            "sim.noise.pressure_std:=0.002".into(),
            "sim.noise.force_std:=2.0".into(),
            "sim.noise.velocity_std:=0.01".into(),
        ],
    );
    let r = request(37, &["swing", "--freq", "2"]);
    println!("2 Hz on the identified model: {r}");
    assert_eq!(r["success"], true, "{r}");
    assert!(r["max_abs_error"].as_f64().unwrap() <= 0.1, "{r}");
    assert!(r["rms_error"].as_f64().unwrap() <= 0.02, "{r}");
    assert!(r["lead_in_max_motor"].as_f64().unwrap() <= 30.0, "{r}");
    assert!(r["after_max_speed"].as_f64().unwrap() < 0.05, "{r}");
}
