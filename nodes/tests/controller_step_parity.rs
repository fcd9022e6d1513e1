//! The controller nodes' loop ([`LoopCore`] of the PAM converter and of the motor stabilizer)
//! and the offline closed loop ([`Controllers`]) are one implementation: fed the same joint
//! states, load-cell readings and plans, they command bit for bit the same.

use pe_hybrid::control::closed_loop::Controllers;
use pe_hybrid::control::MotorSettings;
use pe_hybrid::model::ModelParams;
use pe_hybrid::plan::plan;
use pe_hybrid::plant::{Command, Plant, SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::State;
use pe_hybrid_msgs::{Header, HybridTrajectory, JointState, PamState};
use pe_hybrid_nodes::convert::{planned_trajectory, release_msg, trajectory_msg};
use pe_hybrid_nodes::nodes::control_loop::core::LoopCore;
use pe_hybrid_nodes::nodes::motor_stabilizer::{MotorNode, MotorStabilizerParams};
use pe_hybrid_nodes::nodes::pam_converter::{PamConverterParams, PamNode};
use pe_hybrid_nodes::ros::time::{to_seconds, to_time};
use std::time::{Duration, Instant};

/// What arrives on the trajectory topic before the joint state of step `k`.
fn arrivals(k: usize, swing: &pe_hybrid::plan::Plan, dt: f64) -> Vec<HybridTrajectory> {
    match k {
        // Before any joint state: checked against the first one.
        0 => vec![trajectory_msg(swing, 1, Some(0.02))],
        // A plan of another id, taking over at its start.
        250 => vec![trajectory_msg(swing, 2, Some(1.2))],
        // The next policy of plan 2, then the same again (not newer: ignored).
        375 => vec![trajectory_msg(swing, 2, Some(1.6))],
        425 => vec![trajectory_msg(swing, 2, Some(1.6))],
        // A plan that ended before it arrived.
        500 => vec![release_msg(3, 0.5, dt, 0.0)],
        // A controlled end from the arm's state: the last plan, which ends.
        600 => vec![release_msg(4, 2.6, dt, 0.0)],
        _ => vec![],
    }
}

#[test]
fn the_nodes_step_and_the_closed_loop_command_bit_for_bit_the_same() {
    let model = ModelParams::default();
    let preset = Preset::builtin("paper-deg").unwrap();
    let mut spec = preset
        .to_spec(&Overrides {
            frequency: Some(2.0),
            duration: Some(2.0),
            ..Default::default()
        })
        .unwrap();
    spec.initial_state = Some(State::zeros());
    let swing = plan(&model, &spec, &preset.solver, |_| {}).unwrap();

    let pam_params = PamConverterParams::default();
    let motor_params = MotorStabilizerParams {
        motor: MotorSettings {
            motor_limit: spec.motor_limit,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut pam = LoopCore::<PamNode>::new(pam_params.clone()).unwrap();
    let mut motor = LoopCore::<MotorNode>::new(motor_params.clone()).unwrap();
    let mut offline = Controllers::new(&model, pam_params.pi, motor_params.motor).unwrap();
    let mut plant = SimPlant::new(&model, &SimConfig::default());
    let clock = Instant::now();
    let (mut pressures, mut torques, mut missing) = (0usize, 0usize, 0usize);
    // The last step whose load-cell reading was delivered, and that reading.
    let mut plant_before = (0usize, 0.0);
    let mut said = Vec::new();
    for k in 0..800 {
        let m = plant.read().unwrap();
        for msg in arrivals(k, &swing, model.dt) {
            pam.on_trajectory(&msg);
            motor.on_trajectory(&msg);
            if let Some(p) = planned_trajectory(&msg).unwrap() {
                offline.offer(p);
            }
        }
        let header = Header::at(to_time(m.time));
        // The load cell's reading is lost for a few steps: feed-forward only.
        let load_cell = !(300..306).contains(&k);
        if load_cell {
            plant_before = (k, m.pam_torque);
            let reading = PamState {
                header: header.clone(),
                pressure: m.pressure,
                pressure_command: 0.0,
                force: 0.0,
                torque: m.pam_torque,
                contraction: 0.0,
            };
            pam.on_pam_state(&reading);
            motor.on_pam_state(&reading);
        } else {
            missing += 1;
        }
        let js = JointState {
            header: header.clone(),
            name: vec!["knee".into()],
            position: vec![m.theta],
            velocity: vec![m.theta_dot],
            effort: vec![],
        };
        let now = clock + Duration::from_millis(4 * k as u64);
        pam.on_joint_state(&js, now);
        motor.on_joint_state(&js, now);
        let p = pam.outbox().command.take().expect("a pressure command");
        let q = motor.outbox().command.take().expect("a motor command");
        said.extend(motor.outbox().notes.drain(..).map(|n| format!("{n:?}")));
        pam.outbox().notes.clear();
        // The sample the nodes took: the load cell's reading of this step, or of the one
        // before within two periods, or none.
        let sample = pam.last_sample().unwrap();
        assert_eq!(motor.last_sample(), Some(sample));
        assert_eq!(sample.t, to_seconds(&header.stamp));
        let expected = match k {
            300 | 301 => Some(plant_before.1),
            302..306 => None,
            _ => Some(m.pam_torque),
        };
        assert_eq!(sample.pam_torque, expected, "step {k}");
        let c = offline.command_at(&sample);
        assert_eq!(
            (p.pressure.to_bits(), q.torque.to_bits()),
            (c.pressure.to_bits(), c.motor_torque.to_bits()),
            "step {k}: the nodes command {} MPa, {} N m; the closed loop {} MPa, {} N m",
            p.pressure,
            q.torque,
            c.pressure,
            c.motor_torque
        );
        pressures += usize::from(p.pressure > 0.01);
        torques += usize::from(q.torque.abs() > 0.1);
        plant
            .write(&Command {
                pressure: p.pressure,
                motor_torque: q.torque,
            })
            .unwrap();
        plant.advance(model.dt).unwrap();
    }
    // The run went through every way a plan arrives and ends.
    for what in [
        "plan 2 took over at t = 1.200",
        "plan 3 ended before it arrived",
        "plan 4 took over at t = 2.600",
        "plan 4 finished",
    ] {
        assert!(
            said.iter().any(|s| s.contains(what)),
            "no {what:?} in {said:#?}"
        );
    }
    // Both actuators followed the plans.
    println!("{pressures} steps pressurised, {torques} with motor torque, {missing} without the load cell");
    assert!(pressures > 300 && torques > 300, "{pressures} {torques}");
}

#[test]
fn a_joint_state_without_the_controllers_joint_is_refused_by_name() {
    let mut pam = LoopCore::<PamNode>::new(PamConverterParams::default()).unwrap();
    let js = JointState {
        header: Header::at(to_time(1.0)),
        name: vec!["hip".into()],
        position: vec![0.3],
        velocity: vec![0.0],
        effort: vec![],
    };
    pam.on_joint_state(&js, Instant::now());
    let out = pam.outbox();
    assert!(out.command.is_none());
    let said = format!("{:?}", out.notes);
    assert!(said.contains("`knee`") && said.contains("hip"), "{said}");
}
