//! A CDR round trip per type, and the byte layout of a few against ROS 2's CDR rules.

use byteorder::LittleEndian;
use pe_hybrid_msgs::*;
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

fn roundtrip<T: Serialize + DeserializeOwned + PartialEq + Debug>(v: &T) -> Vec<u8> {
    let bytes = cdr_encoding::to_vec::<T, LittleEndian>(v).unwrap();
    let (back, used) = cdr_encoding::from_bytes::<T, LittleEndian>(&bytes).unwrap();
    assert_eq!(&back, v);
    assert_eq!(used, bytes.len());
    bytes
}

fn header() -> Header {
    Header {
        stamp: Time::new(12, 345),
        frame_id: "knee".into(),
    }
}

#[test]
fn every_type_round_trips() {
    roundtrip(&header());
    roundtrip(&JointState {
        header: header(),
        name: vec!["knee".into()],
        position: vec![0.5],
        velocity: vec![-1.25],
        effort: vec![3.0],
    });
    roundtrip(&Clock {
        clock: Time::new(1, 2),
    });
    roundtrip(&DiagnosticArray {
        header: header(),
        status: vec![DiagnosticStatus {
            level: DiagnosticStatus::WARN,
            name: "pam_converter".into(),
            message: "clamped".into(),
            hardware_id: "pe_arm".into(),
            values: vec![KeyValue {
                key: "pressure".into(),
                value: "0.6".into(),
            }],
        }],
    });
    roundtrip(&HybridTrajectory {
        header: header(),
        plan_id: 7,
        dt: 0.004,
        t: vec![0.0, 0.004],
        theta: vec![0.1, 0.2],
        theta_dot: vec![0.0, 1.0],
        tau_pam: vec![10.0, 11.0],
        u_pam: vec![1.0, -1.0],
        tau_motor: vec![0.5, -0.5],
        theta_ref: vec![0.1, 0.2],
        theta_dot_ref: vec![0.0, 1.0],
        feedback_gains: (0..12).map(f64::from).collect(),
        tracking_start: 1,
        tracking_end: 2,
        gentle_motor_limit: 30.0,
        hold_at_end: true,
    });
    roundtrip(&PamState {
        header: header(),
        pressure: 0.3,
        pressure_command: 0.31,
        force: 800.0,
        torque: 20.0,
        contraction: 0.05,
    });
    roundtrip(&PressureCommand {
        header: header(),
        plan_id: 3,
        pressure: 0.3,
        feedforward: 0.29,
        correction: 0.01,
        desired_torque: 20.0,
        saturated: true,
    });
    roundtrip(&MotorCommand {
        header: header(),
        plan_id: 3,
        torque: -2.0,
        feedforward: -1.5,
        feedback: -0.5,
        mode: MotorCommand::MODE_LQR,
        saturated: false,
    });
    roundtrip(&PlanTrajectoryRequest {
        task: "swing".into(),
        preset: "".into(),
        frequency: 2.0,
        execute: true,
        ..Default::default()
    });
    roundtrip(&PlanTrajectoryResponse {
        success: true,
        message: "ok".into(),
        plan_id: 9,
        cost: 1.5,
        iterations: 8,
        solve_time: 0.003,
        n_steps: 2500,
    });
}

#[test]
fn layout_follows_ros2_cdr() {
    // Header: int32 sec, uint32 nanosec, then string = u32 length incl. NUL, bytes, NUL.
    let b = roundtrip(&header());
    assert_eq!(
        b,
        [12, 0, 0, 0, 0x59, 1, 0, 0, 5, 0, 0, 0, b'k', b'n', b'e', b'e', 0]
    );
    // A float64 after a bool is aligned to 8; a sequence is a u32 count then its elements.
    let c = roundtrip(&PlanTrajectoryResponse {
        success: true,
        message: String::new(),
        plan_id: 1,
        cost: 2.0,
        iterations: 3,
        solve_time: 4.0,
        n_steps: 5,
    });
    // bool(1) pad(3) strlen=1 (4) '\0'(1) pad(7) u64 plan_id at 16, f64 cost at 24, u32 at 32, pad 4, f64 at 40, u32 at 48
    assert_eq!(c.len(), 52);
    assert_eq!(c[0], 1);
    assert_eq!(&c[4..8], &1u32.to_le_bytes());
    assert_eq!(&c[16..24], &1u64.to_le_bytes());
    assert_eq!(&c[24..32], &2.0f64.to_le_bytes());
    assert_eq!(&c[32..36], &3u32.to_le_bytes());
    assert_eq!(&c[40..48], &4.0f64.to_le_bytes());
    assert_eq!(&c[48..52], &5u32.to_le_bytes());
}

#[test]
fn service_type_names_follow_ros2() {
    assert_eq!(
        JointState::type_name().dds_msg_type(),
        "sensor_msgs::msg::dds_::JointState_"
    );
    assert_eq!(
        HybridTrajectory::type_name().dds_msg_type(),
        "pe_hybrid_msgs::msg::dds_::HybridTrajectory_"
    );
}

#[test]
fn msg_files_list_the_rust_fields_in_order() {
    // The .msg files are the source of truth: their field names, in order, are the Rust ones.
    let check = |file: &str, fields: &[&str]| {
        let text =
            std::fs::read_to_string(format!("{}/{file}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let names: Vec<&str> = text
            .lines()
            .map(|l| l.split('#').next().unwrap().trim())
            .filter(|l| !l.is_empty() && !l.contains('=') && *l != "---")
            .map(|l| l.split_whitespace().nth(1).unwrap())
            .collect();
        assert_eq!(names, fields, "{file}");
    };
    check(
        "msg/HybridTrajectory.msg",
        &[
            "header",
            "plan_id",
            "dt",
            "t",
            "theta",
            "theta_dot",
            "tau_pam",
            "u_pam",
            "tau_motor",
            "theta_ref",
            "theta_dot_ref",
            "feedback_gains",
            "tracking_start",
            "tracking_end",
            "gentle_motor_limit",
            "hold_at_end",
        ],
    );
    check(
        "msg/PamState.msg",
        &[
            "header",
            "pressure",
            "pressure_command",
            "force",
            "torque",
            "contraction",
        ],
    );
    check(
        "msg/PressureCommand.msg",
        &[
            "header",
            "plan_id",
            "pressure",
            "feedforward",
            "correction",
            "desired_torque",
            "saturated",
        ],
    );
    check(
        "msg/MotorCommand.msg",
        &[
            "header",
            "plan_id",
            "torque",
            "feedforward",
            "feedback",
            "mode",
            "saturated",
        ],
    );
    check(
        "srv/PlanTrajectory.srv",
        &[
            "task",
            "preset",
            "frequency",
            "amplitude",
            "offset",
            "duration",
            "target_angle",
            "execute",
            "mpc",
            "success",
            "message",
            "plan_id",
            "cost",
            "iterations",
            "solve_time",
            "n_steps",
        ],
    );
    // The action's goal, result and feedback, in order, are the fields of the structs in
    // src/execute_task.rs, in the order declared there.
    let source = std::fs::read_to_string(format!(
        "{}/src/execute_task.rs",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let rust: Vec<&str> = source
        .lines()
        .map(str::trim)
        .filter_map(|l| l.strip_prefix("pub "))
        .filter_map(|l| l.split_once(':').map(|(name, _)| name))
        .filter(|name| !name.contains(' '))
        .collect();
    assert!(rust.contains(&"mpc") && rust.len() > 30, "{rust:?}");
    check("action/ExecuteTask.action", &rust);
}
