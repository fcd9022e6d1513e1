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
        let mut spec = p
            .to_spec(&Overrides {
                duration: Some(0.5),
                ..Default::default()
            })
            .unwrap();
        spec.initial_state = Some(State::zeros());
        spec.phases = Some(pe_hybrid::phases::PhaseSettings::default());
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
