//! Between the core's types and the messages.

use crate::ros::time::{to_seconds, to_time};
use nalgebra::Matrix2x3;
use pe_hybrid::control::PlannedTrajectory;
use pe_hybrid::phases::PhaseSpan;
use pe_hybrid::plan::Plan;
use pe_hybrid::{Control, State};
use pe_hybrid_msgs::{Header, HybridTrajectory};

/// A plan as the trajectory message; `start` = execution start on the plant clock (None:
/// not to be executed, stamp zero).
pub fn trajectory_msg(plan: &Plan, plan_id: u64, start: Option<f64>) -> HybridTrajectory {
    let s = &plan.solution;
    let n = s.controls.len();
    steps_msg(
        plan.dt,
        &s.states[..n],
        &s.controls,
        &s.gains,
        &plan.reference[..n],
        (plan.span, plan.gentle_motor_limit),
        plan_id,
        start,
    )
}

/// The position and velocity of joint `name` in a joint state, when it names the joint and
/// both are finite.
pub fn joint_sample(m: &pe_hybrid_msgs::JointState, name: &str) -> Option<(f64, f64)> {
    let i = m.name.iter().position(|n| n == name)?;
    let (theta, rate) = (*m.position.get(i)?, *m.velocity.get(i)?);
    (theta.is_finite() && rate.is_finite()).then_some((theta, rate))
}

/// A plan of one step at rest at `angle`, starting at `start`, with no feed-forward and no
/// feedback: it ends at once, so that the controllers drop whatever plan they follow and go
/// safe (the plant bridge stopped applying commands: no plan of before may act when it is
/// activated again).
pub fn release_msg(plan_id: u64, start: f64, dt: f64, angle: f64) -> HybridTrajectory {
    steps_msg(
        dt,
        &[State::new(angle, 0.0, 0.0)],
        &[Control::zeros()],
        &[Matrix2x3::zeros()],
        &[(angle, 0.0)],
        // Not a task's step: the upright LQR does not take it for a swing-up to hold.
        (
            PhaseSpan {
                tracking_start: 0,
                tracking_end: 0,
                hold_at_end: false,
            },
            f64::INFINITY,
        ),
        plan_id,
        Some(start),
    )
}

/// An MPC policy as the trajectory message, with `reference` from its first step on (the
/// execution's, from the policy's window offset).
pub fn policy_msg(policy: &PlannedTrajectory, reference: &[(f64, f64)]) -> HybridTrajectory {
    let n = policy.len();
    let last = reference.last().copied().unwrap_or((0.0, 0.0));
    let reference: Vec<(f64, f64)> = (0..n)
        .map(|k| reference.get(k).copied().unwrap_or(last))
        .collect();
    steps_msg(
        policy.dt,
        &policy.states,
        &policy.controls,
        &policy.gains,
        &reference,
        (policy.span, policy.gentle_motor_limit),
        policy.plan_id,
        Some(policy.start),
    )
}

/// The identification experiment's plan as a trajectory message (the planner's `excite`
/// task): the set point is both the planned state and the reference.
pub fn excite_msg(
    plan: &pe_hybrid::identify::excite_plan::ExcitePlan,
    plan_id: u64,
    start: Option<f64>,
) -> HybridTrajectory {
    steps_msg(
        plan.dt,
        &plan.states,
        &plan.controls,
        &plan.gains,
        &plan.reference,
        (plan.span, plan.gentle_motor_limit),
        plan_id,
        start,
    )
}

/// The message of N steps: x_k, u_k, L_k and the reference at k < N, with its phases and
/// the motor limit outside the task.
#[allow(clippy::too_many_arguments)]
fn steps_msg(
    dt: f64,
    states: &[State],
    controls: &[Control],
    gains: &[Matrix2x3<f64>],
    reference: &[(f64, f64)],
    (span, gentle): (PhaseSpan, f64),
    plan_id: u64,
    start: Option<f64>,
) -> HybridTrajectory {
    let n = controls.len();
    let col = |f: &dyn Fn(usize) -> f64| (0..n).map(f).collect::<Vec<f64>>();
    HybridTrajectory {
        header: Header::at(to_time(start.unwrap_or(0.0))),
        plan_id,
        dt,
        t: col(&|k| k as f64 * dt),
        theta: col(&|k| states[k][0]),
        theta_dot: col(&|k| states[k][1]),
        tau_pam: col(&|k| states[k][2]),
        u_pam: col(&|k| controls[k][0]),
        tau_motor: col(&|k| controls[k][1]),
        theta_ref: col(&|k| reference[k].0),
        theta_dot_ref: col(&|k| reference[k].1),
        feedback_gains: gains
            .iter()
            .take(n)
            .flat_map(|g| {
                let (a, b) = (g.row(0), g.row(1));
                [a[0], a[1], a[2], b[0], b[1], b[2]]
            })
            .collect(),
        tracking_start: span.tracking_start as u32,
        tracking_end: span.tracking_end as u32,
        gentle_motor_limit: if gentle.is_finite() { gentle } else { 0.0 },
        hold_at_end: span.hold_at_end,
    }
}

/// The trajectory a controller follows, or why the message cannot be one. `None` for a
/// plan that is not to be executed (stamp zero).
pub fn planned_trajectory(msg: &HybridTrajectory) -> Result<Option<PlannedTrajectory>, String> {
    msg.validate()?;
    let start = to_seconds(&msg.header.stamp);
    if start == 0.0 {
        return Ok(None);
    }
    let n = msg.len();
    let g = &msg.feedback_gains;
    Ok(Some(PlannedTrajectory {
        plan_id: msg.plan_id,
        start,
        dt: msg.dt,
        states: (0..n)
            .map(|k| State::new(msg.theta[k], msg.theta_dot[k], msg.tau_pam[k]))
            .collect(),
        controls: (0..n)
            .map(|k| Control::new(msg.u_pam[k], msg.tau_motor[k]))
            .collect(),
        gains: (0..n)
            .map(|k| Matrix2x3::from_row_slice(&g[6 * k..6 * k + 6]))
            .collect(),
        span: PhaseSpan {
            tracking_start: msg.tracking_start as usize,
            tracking_end: msg.tracking_end as usize,
            hold_at_end: msg.hold_at_end,
        },
        gentle_motor_limit: if msg.gentle_motor_limit > 0.0 {
            msg.gentle_motor_limit
        } else {
            f64::INFINITY
        },
    }))
}

/// The plan as `trajectory_msgs/msg/JointTrajectory`: one point a step, joint `knee`,
/// positions and velocities the planned state, effort the planned total torque (the PAM's
/// torque state and the motor's), `time_from_start` k dt; stamped with the execution start
/// (zero: not executed), as `msg` is.
pub fn joint_trajectory_msg(msg: &HybridTrajectory) -> pe_hybrid_msgs::JointTrajectory {
    use pe_hybrid_msgs::motion::{Duration, JointTrajectoryPoint};
    let points = (0..msg.len())
        .map(|k| JointTrajectoryPoint {
            positions: vec![msg.theta[k]],
            velocities: vec![msg.theta_dot[k]],
            accelerations: vec![],
            effort: vec![msg.tau_pam[k] + msg.tau_motor[k]],
            time_from_start: Duration::from_secs(k as f64 * msg.dt),
        })
        .collect();
    pe_hybrid_msgs::JointTrajectory {
        header: msg.header.clone(),
        joint_names: vec![crate::topics::JOINT.to_string()],
        points,
    }
}

/// `control_msgs/msg/JointTrajectoryControllerState` of one control step, as
/// joint_trajectory_controller fills it: `reference` the plan's step (effort: its planned
/// total torque), `feedback` the measured state (effort: the load cell's PAM torque and the
/// motor's command), `error` their difference, `output` the motor's command (effort); the
/// deprecated `desired`/`actual` repeat `reference`/`feedback`.
pub fn controller_state_msg(
    header: Header,
    step: &pe_hybrid::control::PlanStep,
    since_start: f64,
    measured: (f64, f64, f64),
    motor: f64,
) -> pe_hybrid_msgs::JointTrajectoryControllerState {
    use pe_hybrid_msgs::motion::{Duration, JointTrajectoryPoint};
    let (theta, theta_dot, pam) = measured;
    let at = Duration::from_secs(since_start);
    let point = |p: f64, v: f64, e: f64| JointTrajectoryPoint {
        positions: vec![p],
        velocities: vec![v],
        accelerations: vec![],
        effort: vec![e],
        time_from_start: at,
    };
    let reference = point(
        step.state[0],
        step.state[1],
        step.state[2] + step.control[1],
    );
    let feedback = point(theta, theta_dot, pam + motor);
    let error = point(
        step.state[0] - theta,
        step.state[1] - theta_dot,
        reference.effort[0] - feedback.effort[0],
    );
    pe_hybrid_msgs::JointTrajectoryControllerState {
        header,
        joint_names: vec![crate::topics::JOINT.to_string()],
        desired: reference.clone(),
        actual: feedback.clone(),
        reference,
        feedback,
        error,
        output: JointTrajectoryPoint {
            effort: vec![motor],
            time_from_start: at,
            ..Default::default()
        },
        multi_dof_joint_names: vec![],
        multi_dof_reference: Default::default(),
        multi_dof_feedback: Default::default(),
        multi_dof_error: Default::default(),
        multi_dof_output: Default::default(),
        multi_dof_desired: Default::default(),
        multi_dof_actual: Default::default(),
    }
}

/// Compares this node's suite block with the plant bridge's (JSON from `pe_arm/suite`): the
/// differences as one line, `None` when they agree.
pub fn suite_mismatch(
    here: &pe_hybrid::suite::SuiteBlock,
    there_json: &str,
) -> Result<Option<String>, String> {
    let there: pe_hybrid::suite::SuiteBlock =
        serde_json::from_str(there_json).map_err(|e| e.to_string())?;
    let d = here.differences(&there);
    Ok((!d.is_empty()).then(|| d.join("; ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_controller_state_has_reference_feedback_error_and_output() {
        let step = pe_hybrid::control::PlanStep {
            index: 3,
            dt: 0.004,
            state: State::new(0.5, 1.0, 20.0),
            control: Control::new(0.0, 4.0),
            gain: Matrix2x3::zeros(),
            phase: pe_hybrid::phases::Phase::Tracking,
            motor_limit: None,
        };
        let m = controller_state_msg(
            Header::at(to_time(2.0)),
            &step,
            0.012,
            (0.45, 1.5, 18.0),
            5.0,
        );
        assert_eq!(m.joint_names, ["knee"]);
        assert_eq!(m.reference.positions, [0.5]);
        assert_eq!(m.reference.effort, [24.0]);
        assert_eq!(m.feedback.effort, [23.0]);
        assert!((m.error.positions[0] - 0.05).abs() < 1e-12);
        assert!((m.error.velocities[0] + 0.5).abs() < 1e-12);
        assert_eq!(m.output.effort, [5.0]);
        assert_eq!(
            (m.desired.clone(), m.actual.clone()),
            (m.reference.clone(), m.feedback.clone())
        );
        assert_eq!(m.reference.time_from_start.nanosec, 12_000_000);
        assert!(m.multi_dof_joint_names.is_empty());
    }
    use pe_hybrid::model::ModelParams;
    use pe_hybrid::plan::plan;
    use pe_hybrid::preset::{Overrides, Preset};

    #[test]
    fn plan_survives_the_message() {
        let p = Preset::builtin("paper-deg").unwrap();
        let spec = p
            .to_spec(&Overrides {
                duration: Some(0.2),
                ..Default::default()
            })
            .unwrap();
        let pl = plan(&ModelParams::default(), &spec, &p.solver, |_| {}).unwrap();
        let msg = trajectory_msg(&pl, 5, Some(3.0));
        let back = planned_trajectory(&msg).unwrap().unwrap();
        assert_eq!(back.len(), 50);
        assert_eq!(back.start, 3.0);
        assert_eq!(back.gains[7], pl.solution.gains[7]);
        assert_eq!(back.states[9], pl.solution.states[9]);
        assert!(planned_trajectory(&trajectory_msg(&pl, 5, None))
            .unwrap()
            .is_none());
        let mut bad = msg.clone();
        bad.theta[3] = f64::NAN;
        assert!(planned_trajectory(&bad).unwrap_err().contains("theta[3]"));
        bad.theta.pop();
        assert!(planned_trajectory(&bad)
            .unwrap_err()
            .contains("theta has 49"));
        let mut bad = msg.clone();
        bad.tracking_end = 51;
        assert!(planned_trajectory(&bad)
            .unwrap_err()
            .contains("tracking_end = 51"));
    }

    #[test]
    fn phases_survive_the_message() {
        let p = Preset::builtin("paper-deg").unwrap();
        let spec = p
            .to_spec(&Overrides {
                duration: Some(0.5),
                ..Default::default()
            })
            .unwrap()
            .executed_from(State::zeros(), pe_hybrid::phases::PhaseSettings::default());
        let pl = plan(&ModelParams::default(), &spec, &p.solver, |_| {}).unwrap();
        assert!(pl.span.tracking_start > 0 && pl.span.tracking_end < pl.solution.controls.len());
        let back = planned_trajectory(&trajectory_msg(&pl, 5, Some(3.0)))
            .unwrap()
            .unwrap();
        assert_eq!(back.span, pl.span);
        assert_eq!(back.gentle_motor_limit, 30.0);
        assert_eq!(
            back.step_at(3.0).unwrap().phase,
            pe_hybrid::phases::Phase::LeadIn
        );
        // Without phases: no gentle limit on the wire, none back.
        let plain = plan(
            &ModelParams::default(),
            &Preset::builtin("paper-deg")
                .unwrap()
                .to_spec(&Overrides {
                    duration: Some(0.2),
                    ..Default::default()
                })
                .unwrap(),
            &p.solver,
            |_| {},
        )
        .unwrap();
        let msg = trajectory_msg(&plain, 6, Some(3.0));
        assert_eq!(
            (msg.gentle_motor_limit, msg.tracking_start, msg.tracking_end),
            (0.0, 0, 50)
        );
    }
}
