//! One task's receding-horizon planning loop (docs/model.md §15).

use super::settings::{MpcSettings, MpcSettingsError};
use crate::control::PlannedTrajectory;
use crate::ilqg::{Settings, SolveError, Solver};
use crate::model::{Control, ModelParams, State};
use crate::phases::PhaseSpan;
use crate::plan::Plan;
use crate::preset::{Preset, TaskType};
use crate::task::{HybridProblem, TaskKind};

/// Why an MPC cannot start or a cycle cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    #[error(transparent)]
    Settings(#[from] MpcSettingsError),
    #[error(transparent)]
    Solve(#[from] SolveError),
    #[error("MPC runs swings and swing-ups, not a {0}")]
    Task(&'static str),
    #[error("a cycle at t = {t} s comes before the last one's (t = {last} s)")]
    TimeWentBack { t: f64, last: f64 },
    #[error("the measured state is not finite: {0:?}")]
    NonFiniteState([f64; 3]),
}

/// What one cycle gives.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcCycle {
    /// The policy from the cycle's state on, stamped with the task step it starts at.
    pub policy: PlannedTrajectory,
    /// The task step the window starts at.
    pub offset: usize,
    /// Iterations run (at most the budget).
    pub iterations: usize,
    /// The window's cost after them.
    pub cost: f64,
    /// Whether this window reaches the task's end: the last cycle there is.
    pub last: bool,
}

/// A task's receding-horizon loop: the window problem, a solver whose buffers every cycle
/// reuses, and where the window is. No clocks and no allocation in the solver's loop; a
/// cycle allocates only the policy it hands out.
#[derive(Debug, Clone)]
pub struct Mpc {
    problem: HybridProblem,
    solver: Solver<3, 2>,
    settings: MpcSettings,
    steps: usize,
    dt: f64,
    start: f64,
    plan_id: u64,
    span: PhaseSpan,
    gentle: f64,
    offset: usize,
    last_t: f64,
}

impl Mpc {
    /// The MPC of `plan` (solved offline on `model`), executed from `start` on the plant
    /// clock; its policies carry `plan_id`. A swing re-solves its own cost over each window.
    /// A swing-up's cost is on its final state only, so that a window short of the end has
    /// nothing to aim at: it tracks the offline plan's states with the swing preset's
    /// weights instead (docs/model.md §15).
    pub fn new(
        model: &ModelParams,
        plan: &Plan,
        plan_id: u64,
        start: f64,
        settings: MpcSettings,
        solver_settings: Settings,
    ) -> Result<Self, MpcError> {
        settings.validate(model.dt)?;
        let mut problem = match plan.spec.kind {
            TaskKind::Swing { .. } => HybridProblem::new(model, &plan.spec),
            TaskKind::SwingUp { .. } => {
                let weights = Preset::default_for(TaskType::Swing).weights;
                let reference = plan.solution.states.iter().map(|x| (x[0], x[1])).collect();
                HybridProblem::tracking(
                    model,
                    &weights,
                    reference,
                    plan.solution.states[0],
                    plan.span,
                    plan.spec.motor_limit,
                    plan.gentle_motor_limit,
                )
            }
            TaskKind::Stop { .. } => return Err(MpcError::Task("stop")),
        };
        let steps = settings.steps(model.dt);
        problem.set_window(0, steps);
        let controls = &plan.solution.controls;
        let initial: Vec<Control> = (0..steps)
            .map(|k| controls[k.min(controls.len() - 1)])
            .collect();
        let solver = Solver::new(solver_settings, &problem, &initial)?;
        Ok(Self {
            problem,
            solver,
            settings,
            steps,
            dt: model.dt,
            start,
            plan_id,
            span: plan.span,
            gentle: plan.gentle_motor_limit,
            offset: 0,
            last_t: f64::NEG_INFINITY,
        })
    }

    /// The horizon in samples.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The task step of plant time `t`.
    pub fn task_step(&self, t: f64) -> usize {
        let k = ((t - self.start) / self.dt + 1e-6).floor();
        if k > 0.0 {
            k as usize
        } else {
            0
        }
    }

    /// Whether a cycle at `t` would have nothing left to plan (the task has ended).
    pub fn finished(&self, t: f64) -> bool {
        self.task_step(t) >= self.problem.task_horizon()
    }

    /// One cycle from `x` measured at plant time `t`: shift the last policy to t's step,
    /// re-roll it from `x`, iterate within the budget, and hand out the new policy. `None`
    /// once the task has ended (the last policy handed out covers its end).
    pub fn cycle(&mut self, t: f64, x: State) -> Result<Option<MpcCycle>, MpcError> {
        if !x.iter().all(|v| v.is_finite()) {
            return Err(MpcError::NonFiniteState([x[0], x[1], x[2]]));
        }
        if t < self.last_t {
            return Err(MpcError::TimeWentBack {
                t,
                last: self.last_t,
            });
        }
        let task_n = self.problem.task_horizon();
        let k0 = self.task_step(t);
        if k0 >= task_n {
            return Ok(None);
        }
        self.last_t = t;
        // The solver holds the window at `offset` (0 before the first cycle).
        self.solver.shift(k0 - self.offset);
        self.offset = k0;
        self.problem.set_window(k0, self.steps);
        self.problem.set_initial_state(x);
        self.solver.warm_start(&self.problem)?;
        let mut iterations = 0;
        while iterations < self.settings.iterations && self.solver.stop_reason().is_none() {
            self.solver.iterate(&self.problem);
            iterations += 1;
        }
        self.solver.refresh_gains(&self.problem);
        let emit = self.steps.min(task_n - k0);
        let last = k0 + self.steps >= task_n;
        let rel = |k: usize| k.saturating_sub(k0).min(emit);
        let policy = PlannedTrajectory {
            plan_id: self.plan_id,
            start: self.start + k0 as f64 * self.dt,
            dt: self.dt,
            states: self.solver.states()[..emit].to_vec(),
            controls: self.solver.controls()[..emit].to_vec(),
            gains: self.solver.gains()[..emit].to_vec(),
            span: PhaseSpan {
                tracking_start: rel(self.span.tracking_start),
                tracking_end: rel(self.span.tracking_end),
                hold_at_end: last && self.span.hold_at_end,
            },
            gentle_motor_limit: self.gentle,
        };
        Ok(Some(MpcCycle {
            policy,
            offset: k0,
            iterations,
            cost: self.solver.cost(),
            last,
        }))
    }
}
