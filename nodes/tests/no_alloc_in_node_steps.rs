//! The controller nodes' own step allocates nothing: [`LoopCore::on_pam_state`] and
//! [`LoopCore::on_joint_state`] of the PAM converter and of the motor stabilizer, the
//! command message built, while they follow a plan. Counted with an allocator.
//!
//! What is outside the count, and why: the status on `/diagnostics` is formatted when it
//! changes and once a second (the span counted is shorter than a second, after the first
//! report); `~/controller_state` is off here (`controller_state_every: 0`) because its
//! message is built of `Vec`s; publishing is the DDS stack's and serializes into a buffer of
//! its own.

#[path = "../../tests/common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

use pe_hybrid::model::ModelParams;
use pe_hybrid::plan::plan;
use pe_hybrid::plant::{Command, Plant, SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid_msgs::{Header, JointState, PamState};
use pe_hybrid_nodes::convert::trajectory_msg;
use pe_hybrid_nodes::nodes::control_loop::core::LoopCore;
use pe_hybrid_nodes::nodes::motor_stabilizer::{MotorNode, MotorStabilizerParams};
use pe_hybrid_nodes::nodes::pam_converter::{PamConverterParams, PamNode};
use pe_hybrid_nodes::ros::time::to_time;
use std::time::{Duration, Instant};

#[test]
fn the_controller_nodes_step_allocates_nothing_between_status_reports() {
    let model = ModelParams::default();
    let p = Preset::builtin("paper-deg").unwrap();
    let spec = p
        .to_spec(&Overrides {
            frequency: Some(2.0),
            duration: Some(3.0),
            ..Default::default()
        })
        .unwrap();
    let solved = plan(&model, &spec, &p.solver, |_| {}).unwrap();
    let x0 = solved.solution.states[0];
    let mut arm = SimPlant::new(
        &model,
        &SimConfig {
            initial_angle: x0[0],
            motor_limit: spec.motor_limit,
            ..Default::default()
        },
    );
    let mut pam = LoopCore::<PamNode>::new(PamConverterParams::default()).unwrap();
    let mut motor = LoopCore::<MotorNode>::new(MotorStabilizerParams {
        controller_state_every: 0,
        ..Default::default()
    })
    .unwrap();
    let plan_msg = trajectory_msg(&solved, 1, Some(0.004));
    pam.on_trajectory(&plan_msg);
    motor.on_trajectory(&plan_msg);
    // The messages as they arrive, reused step to step as a subscription's buffer would be.
    let mut js = JointState {
        header: Header::at(to_time(0.0)),
        name: vec!["knee".into()],
        position: vec![0.0],
        velocity: vec![0.0],
        effort: vec![],
    };
    let mut reading = PamState {
        header: Header::at(to_time(0.0)),
        pressure: 0.0,
        pressure_command: 0.0,
        force: 0.0,
        torque: 0.0,
        contraction: 0.0,
    };
    let clock = Instant::now();
    let mut pressurised = 0;
    let mut step = |k: u64| {
        let m = arm.read().unwrap();
        let stamp = to_time(m.time);
        (reading.header.stamp, reading.torque, reading.pressure) =
            (stamp, m.pam_torque, m.pressure);
        (js.header.stamp, js.position[0], js.velocity[0]) = (stamp, m.theta, m.theta_dot);
        let now = clock + Duration::from_millis(4 * k);
        pam.on_pam_state(&reading);
        motor.on_pam_state(&reading);
        pam.on_joint_state(&js, now);
        motor.on_joint_state(&js, now);
        let p = pam.outbox().command.take().expect("a pressure command");
        let q = motor.outbox().command.take().expect("a motor command");
        pam.outbox().notes.clear();
        motor.outbox().notes.clear();
        pressurised += usize::from(p.pressure > 0.01);
        arm.write(&Command {
            pressure: p.pressure,
            motor_torque: q.torque,
        })
        .unwrap();
        arm.advance(model.dt).unwrap();
    };
    // The plan starts and both statuses are reported (the first step sets things up).
    for k in 0..10 {
        step(k);
    }
    // 200 steps: 0.8 s, within a second of the first report.
    let before = allocations();
    for k in 10..210 {
        step(k);
    }
    let counted = allocations() - before;
    assert_eq!(counted, 0, "{counted} allocations in 200 steps");
    assert!(
        pressurised > 150,
        "the PAM was driven in {pressurised} steps"
    );
}
