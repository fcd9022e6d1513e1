//! The receding horizon through the node suite, in real time: `pe_request --mpc`. A binary of
//! its own, so that its 250 policies a second do not load the machine while the lockstep
//! tests of `suite_dds` run (cargo runs test binaries one after another). Starts DDS
//! participants: run in a loopback-only network namespace (tests/run_all.sh).

mod common;
use common::suite::{request, Suite};

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn pe_request_mpc_runs_a_swing_by_receding_horizon_in_real_time() {
    let _suite = Suite::start(
        44,
        false,
        &[
            "plant_bridge",
            "pam_converter",
            "motor_stabilizer",
            "planner",
        ],
    );
    let r = request(44, &["swing", "--freq", "2", "--duration", "2", "--mpc"]);
    assert_eq!(r["end_reason"], "completed", "{r}");
    assert_eq!(r["success"], true, "{r}");
    // The whole task was scored, and tracked as a plan with its gains tracks it.
    assert_eq!(r["samples"], 500, "{r}");
    let rms = r["rms_error"].as_f64().unwrap();
    assert!(rms < 0.05, "MPC RMS tracking error {rms} rad: {r}");
    // Every step got a pressure command: no gap between policies.
    assert_eq!(r["pressure_commands"], r["n_steps"], "{r}");
    // The result reports the cycles: one for (nearly) every joint state of the execution.
    let message = r["message"].as_str().unwrap();
    let cycles: usize = message
        .split(" MPC cycles")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no MPC cycles in the message: {message}"));
    let n = r["n_steps"].as_u64().unwrap() as usize;
    assert!(
        cycles * 10 >= n * 8 && cycles <= n,
        "{cycles} cycles for {n} steps: {message}"
    );
    assert!(message.contains("p99"), "{message}");
    // A cancel in the task: the cycles end, and a controlled end brings the arm to rest.
    let r = request(
        44,
        &[
            "swing",
            "--freq",
            "2",
            "--duration",
            "3",
            "--mpc",
            "--cancel-after",
            "3.5",
        ],
    );
    assert_eq!(r["end_reason"], "canceled", "{r}");
    let stop = r["stop_plan_id"].as_u64().unwrap();
    assert!(stop > r["plan_id"].as_u64().unwrap(), "{r}");
    assert!(r["after_max_speed"].as_f64().unwrap() < 0.05, "{r}");
    assert!(r["message"].as_str().unwrap().contains("MPC cycles"), "{r}");
    // After it, a plain execution is served as usual.
    let r = request(44, &["swing", "--freq", "2", "--duration", "1"]);
    assert_eq!(r["end_reason"], "completed", "{r}");
}
