//! One call from a task to a plan: build the problem, solve it, and measure the result the
//! way docs/model.md §7 defines (RMS tracking error, PAM share of |torque|).
//! Both `pe_plan` and the planner node use this.

use crate::ilqg::{IterationInfo, Settings, Solution, SolveError, Solver, StopReason};
use crate::model::{ModelParams, State};
use crate::phases::PhaseSpan;
use crate::task::{HybridProblem, TaskKind, TaskSpec};

/// Figures of merit of a plan.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PlanMetrics {
    /// Total cost J.
    pub cost: f64,
    /// iLQG iterations.
    pub iterations: usize,
    /// Solver wall time [ms].
    pub solve_ms: f64,
    /// Why the solver stopped.
    pub stop: StopReason,
    /// RMS of `theta_k - theta_ref(t_k)` over the task's steps [rad] (for the swing-up: to
    /// the target). The figures below are of the task's steps too, unless they say otherwise.
    pub rms_error: f64,
    /// `sum d_k / (sum d_k + sum |tau_m,k|)`, d_k the delivered PAM torque.
    pub pam_share: f64,
    /// The state at the task's end, [theta, theta_dot, tau_p] (x_N without a controlled end).
    pub final_state: [f64; 3],
    /// `theta - theta_ref` at the task's end [rad].
    pub final_angle_error: f64,
    /// `theta_dot - theta_dot_ref` at the task's end [rad/s].
    pub final_velocity_error: f64,
    /// max_k |tau_m,k| [N m].
    pub peak_motor_torque: f64,
    /// max |tau_m,k| over the lead-in and the end, 0 without them [N m].
    pub peak_gentle_motor_torque: f64,
    /// max_k d_k [N m].
    pub peak_pam_torque: f64,
}

/// A solved task with everything a report or a controller needs.
#[derive(Debug, Clone)]
pub struct Plan {
    pub spec: TaskSpec,
    pub dt: f64,
    pub solution: Solution<3, 2>,
    /// Delivered PAM torque d_k, k < N.
    pub delivered_pam: Vec<f64>,
    /// `(theta_ref, theta_dot_ref)` at k = 0..=N.
    pub reference: Vec<(f64, f64)>,
    /// Where the lead-in, the task and the end lie.
    pub span: PhaseSpan,
    /// The motor limit of the lead-in and the end [N m] (infinite without them).
    pub gentle_motor_limit: f64,
    pub metrics: PlanMetrics,
}

/// Solves `spec` on `model` (both assumed validated), reporting each iteration to `progress`.
pub fn plan(
    model: &ModelParams,
    spec: &TaskSpec,
    settings: &Settings,
    progress: impl FnMut(&IterationInfo),
) -> Result<Plan, SolveError> {
    let problem = HybridProblem::new(model, spec);
    let mut solver = Solver::new(*settings, &problem, &problem.initial_controls())?;
    let solution = solver.solve(&problem, progress);
    Ok(measure(&problem, spec, model.dt, solution))
}

fn measure(problem: &HybridProblem, spec: &TaskSpec, dt: f64, solution: Solution<3, 2>) -> Plan {
    let n = solution.controls.len();
    let reference: Vec<(f64, f64)> = (0..=n).map(|k| problem.cost().reference(k)).collect();
    let delivered_pam: Vec<f64> = (0..n)
        .map(|k| {
            problem
                .dynamics()
                .delivered_pam_torque(&solution.states[k], &solution.controls[k])
        })
        .collect();
    let span = problem.span();
    let task = span.tracking_start..span.tracking_end;
    let e2: f64 = task
        .clone()
        .map(|k| (solution.states[k][0] - reference[k].0).powi(2))
        .sum();
    let pam: f64 = delivered_pam[task.clone()].iter().sum();
    let motor: f64 = solution.controls[task.clone()]
        .iter()
        .map(|u| u[1].abs())
        .sum();
    let x_n: State = solution.states[task.end];
    let gentle = (0..n)
        .filter(|k| !task.contains(k))
        .map(|k| solution.controls[k][1].abs())
        .fold(0.0, f64::max);
    let metrics = PlanMetrics {
        cost: solution.cost,
        iterations: solution.iterations,
        solve_ms: solution.solve_time.as_secs_f64() * 1e3,
        stop: solution.stop,
        rms_error: (e2 / task.len().max(1) as f64).sqrt(),
        pam_share: if pam + motor > 0.0 {
            pam / (pam + motor)
        } else {
            0.0
        },
        final_state: [x_n[0], x_n[1], x_n[2]],
        final_angle_error: x_n[0] - reference[task.end].0,
        final_velocity_error: x_n[1] - reference[task.end].1,
        peak_motor_torque: solution
            .controls
            .iter()
            .map(|u| u[1].abs())
            .fold(0.0, f64::max),
        peak_gentle_motor_torque: gentle,
        peak_pam_torque: delivered_pam[task].iter().copied().fold(0.0, f64::max),
    };
    Plan {
        spec: *spec,
        dt,
        solution,
        delivered_pam,
        reference,
        span,
        gentle_motor_limit: if span == PhaseSpan::task_only(n) {
            f64::INFINITY
        } else {
            problem.gentle_limit()
        },
        metrics,
    }
}

impl Plan {
    /// The plan as the controllers follow it, starting at `start` on the plant clock.
    pub fn executable(&self, plan_id: u64, start: f64) -> crate::control::PlannedTrajectory {
        let s = &self.solution;
        let n = s.controls.len();
        crate::control::PlannedTrajectory {
            plan_id,
            start,
            dt: self.dt,
            states: s.states[..n].to_vec(),
            controls: s.controls.clone(),
            gains: s.gains[..n].to_vec(),
            span: self.span,
            gentle_motor_limit: self.gentle_motor_limit,
        }
    }

    /// The task's name: `swing`, `swing_up` or `stop`.
    pub fn task_name(&self) -> &'static str {
        match self.spec.kind {
            TaskKind::Swing { .. } => "swing",
            TaskKind::SwingUp { .. } => "swing_up",
            TaskKind::Stop { .. } => "stop",
        }
    }
}
