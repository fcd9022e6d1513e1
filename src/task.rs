//! The paper's tasks as iLQG problems: the PE hybrid dynamics (eq. 12) with the swing or
//! swing-up cost, the valve-step bounds of docs/model.md §4 and the motor limit.

use crate::cost::{DiagonalDerivs, TrackingCost, Weights};
use crate::ilqg::{Bounds, Problem, QExpansion, StepDerivs};
use crate::model::{Control, HybridDynamics, JacobianEntries, ModelParams, State};
use crate::phases::{PhaseSettings, PhaseSpan, SwingPhases};
use crate::stopping::{stop_reference, StopKind, SwingFade};
use nalgebra::{Matrix2x3, Matrix3, Vector2, Vector3};

/// Which of the paper's tasks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskKind {
    /// Track `offset + amplitude sin(2 pi frequency t)` (Fig. 3).
    Swing {
        frequency: f64,
        amplitude: f64,
        offset: f64,
    },
    /// Reach `target_angle` at rest at the end (Fig. 6).
    SwingUp {
        target_angle: f64,
        target_velocity: f64,
    },
    /// The controlled end of an execution cut short, from `initial_state`
    /// (docs/model.md §13): a swing's fade-out from where it is, or (`None`) a brake to a
    /// stop; then lowered to the hanging arm. Needs `phases`.
    Stop { fade: Option<SwingFade> },
}

impl TaskKind {
    /// A swing's `(frequency, amplitude, offset)`; `None` for the other tasks.
    pub fn swing(&self) -> Option<crate::stopping::SwingParams> {
        match *self {
            TaskKind::Swing {
                frequency,
                amplitude,
                offset,
            } => Some((frequency, amplitude, offset)),
            _ => None,
        }
    }
}

/// A fully specified task: what to do, for how long, with which weights and motor limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSpec {
    pub kind: TaskKind,
    /// Duration [s]; N = round(duration / dt).
    pub duration: f64,
    pub weights: Weights,
    /// |tau_m| <= motor_limit [N m].
    pub motor_limit: f64,
    /// Initial state; `None` = the task's default (docs/model.md §7).
    pub initial_state: Option<State>,
    /// A swing's lead-in from the initial state and its controlled end (docs/model.md §12);
    /// `None` = the task alone, as the paper plans it. A swing-up starts from the hanging
    /// arm within its own motor limit and ends held up by the LQR: it has neither.
    pub phases: Option<PhaseSettings>,
}

impl TaskSpec {
    /// The task as an execution plans it: from `x0`, with a lead-in to the task and a
    /// controlled end (docs/model.md §12).
    pub fn executed_from(mut self, x0: State, phases: PhaseSettings) -> Self {
        self.initial_state = Some(x0);
        self.phases = Some(phases);
        self
    }
}

/// Which actuators a plan may use (to check the paper's claim that neither alone suffices).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Actuators {
    /// PAM and motor (the PE hybrid).
    #[default]
    Both,
    /// The PAM alone: the motor limit is 0.
    PamOnly,
    /// The motor alone: the PAM torque limit is 0 everywhere.
    MotorOnly,
}

impl Actuators {
    /// Restricts `model` and `spec` to these actuators.
    pub fn restrict(&self, model: &mut ModelParams, spec: &mut TaskSpec) {
        match self {
            Actuators::Both => {}
            Actuators::PamOnly => spec.motor_limit = 0.0,
            Actuators::MotorOnly => {
                model.limits.tau_p_max = 0.0;
                model.limits.tau_p_base = 0.0;
                if let Some(x0) = spec.initial_state.as_mut() {
                    x0[2] = 0.0;
                }
            }
        }
    }
}

/// The PE hybrid arm with a task's cost.
#[derive(Debug, Clone)]
pub struct HybridProblem {
    dynamics: HybridDynamics,
    cost: TrackingCost,
    x0: State,
    motor_limit: f64,
    span: PhaseSpan,
    /// The motor limit outside the task's steps (lead-in and end) [N m].
    gentle_limit: f64,
    /// A receding window: the solver's step 0 is the task's step `offset`, and the horizon
    /// is `window` steps (docs/model.md §15). `None`: the whole task.
    offset: usize,
    window: Option<usize>,
}

impl HybridProblem {
    /// Builds the problem; `model` and `spec` are assumed validated.
    pub fn new(model: &ModelParams, spec: &TaskSpec) -> Self {
        let dynamics = HybridDynamics::new(model);
        let n = ((spec.duration / model.dt).round() as usize).max(1);
        let swing_x0 = |offset: f64| State::new(offset, 0.0, model.mgl() * offset.sin());
        let (cost, x0, span) = match spec.kind {
            TaskKind::Swing {
                frequency,
                amplitude,
                offset,
            } => {
                // At rest on the reference, the PAM holding gravity.
                let x0 = spec.initial_state.unwrap_or(swing_x0(offset));
                match &spec.phases {
                    None => (
                        TrackingCost::swing(
                            &spec.weights,
                            model.dt,
                            n,
                            offset,
                            amplitude,
                            frequency,
                        ),
                        x0,
                        PhaseSpan::task_only(n),
                    ),
                    Some(settings) => {
                        let swing = SwingPhases {
                            offset,
                            amplitude,
                            frequency,
                            duration: spec.duration,
                        };
                        let p = swing.reference(settings, (x0[0], x0[1]), model.dt);
                        (
                            TrackingCost::tracking(&spec.weights, model.dt, p.reference),
                            x0,
                            p.span,
                        )
                    }
                }
            }
            TaskKind::SwingUp {
                target_angle,
                target_velocity,
            } => (
                TrackingCost::swing_up(&spec.weights, model.dt, n, target_angle, target_velocity),
                spec.initial_state.unwrap_or(State::zeros()),
                // Executed, it holds where it ends: the arm is never left to fall from there.
                PhaseSpan {
                    hold_at_end: spec.phases.is_some(),
                    ..PhaseSpan::task_only(n)
                },
            ),
            TaskKind::Stop { fade } => {
                let x0 = spec.initial_state.unwrap_or(State::zeros());
                let settings = spec.phases.unwrap_or_default();
                let kind = fade.map_or(StopKind::ComeToRest, StopKind::SwingEnd);
                let p = stop_reference(&kind, &settings, (x0[0], x0[1]), model.dt)
                    .expect("a stop that is not Finish has a reference");
                (
                    TrackingCost::tracking(&spec.weights, model.dt, p.reference),
                    x0,
                    p.span,
                )
            }
        };
        let gentle_limit = spec.phases.map_or(spec.motor_limit, |p| {
            p.lead_in_motor_limit.min(spec.motor_limit)
        });
        Self {
            dynamics,
            cost,
            x0,
            motor_limit: spec.motor_limit,
            span,
            gentle_limit,
            offset: 0,
            window: None,
        }
    }

    /// Tracking of a sampled reference (`n + 1` samples) from `x0` with `weights`' running
    /// terms: what a receding horizon follows where the task's own cost is on its final state
    /// only (a swing-up tracks its offline plan; docs/model.md §15).
    pub fn tracking(
        model: &ModelParams,
        weights: &Weights,
        reference: Vec<(f64, f64)>,
        x0: State,
        span: PhaseSpan,
        motor_limit: f64,
        gentle_limit: f64,
    ) -> Self {
        Self {
            dynamics: HybridDynamics::new(model),
            cost: TrackingCost::tracking(weights, model.dt, reference),
            x0,
            motor_limit,
            span,
            gentle_limit: gentle_limit.min(motor_limit),
            offset: 0,
            window: None,
        }
    }

    /// Sets x_0 (the state a receding-horizon cycle starts from).
    pub fn set_initial_state(&mut self, x0: State) {
        self.x0 = x0;
    }

    /// Makes the solver see `steps` steps from the task's step `offset` on. Past the task's
    /// end the reference holds its last sample and the motor has its gentle limit; the
    /// task's terminal cost applies only to a window that reaches the end.
    pub fn set_window(&mut self, offset: usize, steps: usize) {
        self.offset = offset;
        self.window = Some(steps.max(1));
    }

    /// The task's own horizon N (whatever the window).
    pub fn task_horizon(&self) -> usize {
        self.cost.horizon()
    }

    /// The task's step of the solver's step k.
    #[inline]
    fn task_step(&self, k: usize) -> usize {
        (self.offset + k).min(self.cost.horizon())
    }

    /// Where the lead-in, the task and the end lie.
    pub fn span(&self) -> PhaseSpan {
        self.span
    }

    /// The motor limit of step k [N m]: the task's, or the gentle one of the lead-in and end.
    pub fn motor_limit_at(&self, k: usize) -> f64 {
        if k < self.span.tracking_start || k >= self.span.tracking_end {
            self.gentle_limit
        } else {
            self.motor_limit
        }
    }

    /// The motor limit outside the task [N m].
    pub fn gentle_limit(&self) -> f64 {
        self.gentle_limit
    }

    /// The dynamics.
    pub fn dynamics(&self) -> &HybridDynamics {
        &self.dynamics
    }

    /// The cost.
    pub fn cost(&self) -> &TrackingCost {
        &self.cost
    }

    /// The motor limit [N m].
    pub fn motor_limit(&self) -> f64 {
        self.motor_limit
    }

    /// The initial controls the planner starts from: motor off, the valve held. From an
    /// empty muscle (`tau_p < 0`, docs/model.md §4) the valve first fills it, toward the
    /// target `|tau_p|`, until its torque reaches 0, and then holds: below 0 eq. (12)
    /// delivers nothing and passes no gradient, so the solver, started from a muscle that
    /// never fills, would not find the PAM at all. (With the paper's printed `beta < 0`
    /// the lag runs away from its target: nothing is filled.)
    pub fn initial_controls(&self) -> Vec<Control> {
        let n = Problem::horizon(self);
        let beta = self.dynamics.beta();
        let fill = -self.x0[2];
        let mut tau = self.x0[2];
        (0..n)
            .map(|_| {
                let u1 = if tau < 0.0 && beta > 0.0 {
                    fill - tau
                } else {
                    0.0
                };
                tau += beta * u1;
                Control::new(u1, 0.0)
            })
            .collect()
    }
}

impl Problem<3, 2> for HybridProblem {
    fn horizon(&self) -> usize {
        self.window.unwrap_or(self.cost.horizon())
    }

    fn initial_state(&self) -> State {
        self.x0
    }

    #[inline]
    fn step(&self, _k: usize, x: &State, u: &Control) -> State {
        self.dynamics.step(x, u)
    }

    #[inline]
    fn running_cost(&self, k: usize, x: &State, u: &Control) -> f64 {
        self.cost.running(self.task_step(k), x, u)
    }

    #[inline]
    fn terminal_cost(&self, x: &State) -> f64 {
        let end = self.offset + self.horizon();
        if end >= self.cost.horizon() {
            self.cost.terminal_at(self.cost.horizon(), x)
        } else {
            0.0
        }
    }

    #[inline]
    fn derivatives(&self, k: usize, x: &State, u: &Control) -> StepDerivs<3, 2> {
        let (fx, fu) = self.dynamics.jacobians(x, u);
        let c = self.cost.running_derivs(self.task_step(k), x, u);
        StepDerivs {
            fx,
            fu,
            lx: c.lx,
            lu: c.lu,
            lxx: c.lxx,
            luu: c.luu,
            lux: c.lux,
        }
    }

    type Linearization = (JacobianEntries, DiagonalDerivs);

    #[inline]
    fn linearize(&self, k: usize, x: &State, u: &Control) -> Self::Linearization {
        (
            self.dynamics.jacobian_entries(x, u),
            self.cost.running_derivs_diagonal(self.task_step(k), x, u),
        )
    }

    #[inline]
    fn q_expansion(
        &self,
        (e, l): &Self::Linearization,
        vx: &Vector3<f64>,
        vxx: &Matrix3<f64>,
    ) -> QExpansion<3, 2> {
        crate::q_expansion::q_expansion(e, l, vx, vxx)
    }

    #[inline]
    fn control_box(&self, k: usize, x: &State) -> (Control, Control) {
        let motor_limit = self.motor_limit_at(self.offset + k);
        let (lower, upper) = self.dynamics.valve_step_range(x);
        (
            Control::new(lower, -motor_limit),
            Control::new(upper, motor_limit),
        )
    }

    #[inline]
    fn terminal_derivatives(&self, x: &State) -> (Vector3<f64>, Matrix3<f64>) {
        let end = self.offset + self.horizon();
        if end >= self.cost.horizon() {
            self.cost.terminal_derivs_at(self.cost.horizon(), x)
        } else {
            (Vector3::zeros(), Matrix3::zeros())
        }
    }

    #[inline]
    fn bounds(&self, k: usize, x: &State) -> Bounds<3, 2> {
        let motor_limit = self.motor_limit_at(self.offset + k);
        let v = self.dynamics.valve_step_bounds(x);
        let mut d_lower = Matrix2x3::zeros();
        let mut d_upper = Matrix2x3::zeros();
        d_lower.set_row(0, &v.d_lower);
        d_upper.set_row(0, &v.d_upper);
        Bounds {
            lower: Vector2::new(v.lower, -motor_limit),
            upper: Vector2::new(v.upper, motor_limit),
            d_lower,
            d_upper,
        }
    }
}
