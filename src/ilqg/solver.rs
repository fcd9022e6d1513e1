//! The iLQG loop: backward pass, line search, Levenberg-Marquardt regularizer, stopping rules.
//!
//! All buffers are allocated once in [`Solver::new`]; [`Solver::iterate`] allocates nothing.

use super::backward::{backward_pass, ExpectedChange};
use super::policy::Policy;
use super::problem::Problem;
use super::rollout::{rollout_open_loop, rollout_with_law};
use super::settings::{Settings, SettingsError};
use nalgebra::{SMatrix, SVector};
use std::time::{Duration, Instant};

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The cost no longer falls: an accepted step lowered it by less than `tol_cost` of it
    /// with the regularizer at its minimum, or the quadratic model predicts less than that.
    CostConverged,
    /// The feed-forward steps are below `tol_grad` with a small regularizer.
    GradientConverged,
    /// `max_iterations` reached.
    IterationLimit,
    /// The regularizer passed `lambda_max`: no further improvement could be found.
    RegularizerLimit,
}

impl StopReason {
    /// Whether the stop counts as convergence.
    pub fn converged(&self) -> bool {
        matches!(
            self,
            StopReason::CostConverged | StopReason::GradientConverged
        )
    }
}

/// Input the solver cannot start from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error(transparent)]
    Settings(#[from] SettingsError),
    #[error("the horizon is 0 steps")]
    EmptyHorizon,
    #[error("{given} initial controls given for a horizon of {horizon} steps")]
    InitialControlsLength { given: usize, horizon: usize },
    #[error("the initial state is not finite: {0:?}")]
    NonFiniteInitialState(Vec<f64>),
    #[error("the initial rollout's cost is not finite (it diverges or a control is NaN)")]
    NonFiniteInitialCost,
}

/// What one iteration did (for progress reports).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationInfo {
    /// 1-based iteration number.
    pub iteration: usize,
    /// The cost after the iteration.
    pub cost: f64,
    /// The regularizer the backward pass used.
    pub lambda: f64,
    /// The accepted step size, or `None` if the line search found no improvement.
    pub step: Option<f64>,
    /// The actual cost reduction (0 if rejected).
    pub reduction: f64,
    /// The reduction the quadratic model expected for the step tried last.
    pub expected: f64,
    /// Mean relative feed-forward step.
    pub gradient: f64,
    /// How many backward passes failed (non-PD Quu) and raised the regularizer.
    pub backward_failures: usize,
    /// Set if the solver stops after this iteration.
    pub stop: Option<StopReason>,
}

/// The solver's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution<const NX: usize, const NU: usize> {
    /// x_0 .. x_N (N + 1 states).
    pub states: Vec<SVector<f64, NX>>,
    /// u_0 .. u_{N-1}.
    pub controls: Vec<SVector<f64, NU>>,
    /// Feedback gains L_k (N of them).
    pub gains: Vec<SMatrix<f64, NU, NX>>,
    /// Total cost.
    pub cost: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Wall time of [`Solver::solve`].
    pub solve_time: Duration,
    /// Why it stopped.
    pub stop: StopReason,
    /// The largest regularizer used.
    pub max_lambda: f64,
    /// Backward passes that failed and raised the regularizer.
    pub backward_failures: usize,
}

impl<const NX: usize, const NU: usize> Solution<NX, NU> {
    /// The policy a controller follows.
    pub fn policy(&self, dt: f64) -> Policy<NX, NU> {
        Policy::new(
            dt,
            self.states.clone(),
            self.controls.clone(),
            self.gains.clone(),
        )
    }
}

/// A control-limited iLQG solver with preallocated buffers.
#[derive(Debug, Clone)]
pub struct Solver<const NX: usize, const NU: usize> {
    settings: Settings,
    x: Vec<SVector<f64, NX>>,
    u: Vec<SVector<f64, NU>>,
    x_new: Vec<SVector<f64, NX>>,
    u_new: Vec<SVector<f64, NU>>,
    kff: Vec<SVector<f64, NU>>,
    gains: Vec<SMatrix<f64, NU, NX>>,
    cost: f64,
    lambda: f64,
    dlambda: f64,
    iterations: usize,
    max_lambda: f64,
    backward_failures: usize,
    stop: Option<StopReason>,
}

impl<const NX: usize, const NU: usize> Solver<NX, NU> {
    /// Prepares a solve from `initial_controls` (clamped into their boxes by the first rollout).
    pub fn new<P: Problem<NX, NU> + ?Sized>(
        settings: Settings,
        problem: &P,
        initial_controls: &[SVector<f64, NU>],
    ) -> Result<Self, SolveError> {
        settings.validate()?;
        let n = problem.horizon();
        if n == 0 {
            return Err(SolveError::EmptyHorizon);
        }
        if initial_controls.len() != n {
            return Err(SolveError::InitialControlsLength {
                given: initial_controls.len(),
                horizon: n,
            });
        }
        let x0 = problem.initial_state();
        if !x0.iter().all(|v| v.is_finite()) {
            return Err(SolveError::NonFiniteInitialState(
                x0.iter().copied().collect(),
            ));
        }
        let mut u = initial_controls.to_vec();
        let mut x = vec![SVector::zeros(); n + 1];
        let cost = rollout_open_loop(problem, &mut u, &mut x);
        if !cost.is_finite() {
            return Err(SolveError::NonFiniteInitialCost);
        }
        Ok(Self {
            settings,
            x_new: x.clone(),
            u_new: u.clone(),
            x,
            u,
            kff: vec![SVector::zeros(); n],
            gains: vec![SMatrix::zeros(); n],
            cost,
            lambda: settings.lambda_init,
            dlambda: 1.0,
            iterations: 0,
            max_lambda: settings.lambda_init,
            backward_failures: 0,
            stop: None,
        })
    }

    /// The current cost.
    pub fn cost(&self) -> f64 {
        self.cost
    }

    /// The current regularizer.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Why the solver stopped, once it has.
    pub fn stop_reason(&self) -> Option<StopReason> {
        self.stop
    }

    fn raise_lambda(&mut self) {
        let f = self.settings.lambda_factor;
        self.dlambda = (self.dlambda * f).max(f);
        self.lambda = (self.lambda * self.dlambda).max(self.settings.lambda_min);
        self.max_lambda = self.max_lambda.max(self.lambda);
    }

    fn lower_lambda(&mut self) {
        let f = self.settings.lambda_factor;
        self.dlambda = (self.dlambda / f).min(1.0 / f);
        let next = self.lambda * self.dlambda;
        self.lambda = if next > self.settings.lambda_min {
            next
        } else {
            0.0
        };
    }

    /// One iteration: backward pass (raising the regularizer until Quu is positive
    /// definite), then a line search over the new law. Allocates nothing.
    pub fn iterate<P: Problem<NX, NU> + ?Sized>(&mut self, problem: &P) -> IterationInfo {
        self.iterations += 1;
        let mut failures = 0;
        let lambda_used;
        let (expected, gradient): (ExpectedChange, f64) = loop {
            match backward_pass(
                problem,
                &self.settings,
                self.lambda,
                &self.x,
                &self.u,
                &mut self.kff,
                &mut self.gains,
            ) {
                Ok(r) => {
                    lambda_used = self.lambda;
                    break r;
                }
                Err(_) => {
                    failures += 1;
                    self.backward_failures += 1;
                    // Warm starts from a failed pass are meaningless.
                    self.kff.iter_mut().for_each(|k| *k = SVector::zeros());
                    self.raise_lambda();
                    if self.lambda > self.settings.lambda_max {
                        self.stop = Some(StopReason::RegularizerLimit);
                        return IterationInfo {
                            iteration: self.iterations,
                            cost: self.cost,
                            lambda: self.lambda,
                            step: None,
                            reduction: 0.0,
                            expected: 0.0,
                            gradient: f64::NAN,
                            backward_failures: failures,
                            stop: self.stop,
                        };
                    }
                }
            }
        };

        let mut info = IterationInfo {
            iteration: self.iterations,
            cost: self.cost,
            lambda: lambda_used,
            step: None,
            reduction: 0.0,
            expected: 0.0,
            gradient,
            backward_failures: failures,
            stop: None,
        };

        if gradient < self.settings.tol_grad && self.lambda < 1e-5 {
            self.stop = Some(StopReason::GradientConverged);
            info.stop = self.stop;
            return info;
        }
        // The quadratic model itself predicts (almost) nothing more to gain.
        info.expected = -expected.at(1.0);
        if info.expected < self.settings.tol_cost * self.cost.abs() {
            self.stop = Some(StopReason::CostConverged);
            info.stop = self.stop;
            return info;
        }

        for i in 0..self.settings.line_search_steps {
            let alpha = self.settings.step_size(i);
            let new_cost = rollout_with_law(
                problem,
                alpha,
                &self.x,
                &self.u,
                &self.kff,
                &self.gains,
                &mut self.x_new,
                &mut self.u_new,
            );
            let reduction = self.cost - new_cost;
            let exp = -expected.at(alpha);
            info.expected = exp;
            let ratio = if exp > 0.0 {
                reduction / exp
            } else {
                reduction.signum()
            };
            if new_cost.is_finite() && reduction > 0.0 && ratio > self.settings.min_reduction_ratio
            {
                std::mem::swap(&mut self.x, &mut self.x_new);
                std::mem::swap(&mut self.u, &mut self.u_new);
                self.cost = new_cost;
                info.cost = new_cost;
                info.step = Some(alpha);
                info.reduction = reduction;
                break;
            }
        }

        match info.step {
            Some(alpha) => {
                let at_min = self.lambda == 0.0 || self.lambda <= self.settings.lambda_min;
                if alpha >= self.settings.step_lower_lambda {
                    self.lower_lambda();
                } else if alpha <= self.settings.step_raise_lambda {
                    self.raise_lambda();
                }
                if at_min && info.reduction < self.settings.tol_cost * self.cost.abs().max(1e-300) {
                    self.stop = Some(StopReason::CostConverged);
                }
            }
            None => {
                self.raise_lambda();
                if self.lambda > self.settings.lambda_max {
                    self.stop = Some(StopReason::RegularizerLimit);
                }
            }
        }
        if self.stop.is_none() && self.iterations >= self.settings.max_iterations {
            self.stop = Some(StopReason::IterationLimit);
        }
        info.stop = self.stop;
        info
    }

    /// Iterates until a stopping rule fires, calling `progress` after every iteration.
    pub fn solve<P: Problem<NX, NU> + ?Sized>(
        &mut self,
        problem: &P,
        mut progress: impl FnMut(&IterationInfo),
    ) -> Solution<NX, NU> {
        let start = Instant::now();
        while self.stop.is_none() {
            let info = self.iterate(problem);
            progress(&info);
        }
        self.refresh_gains(problem);
        let mut s = self.solution();
        s.solve_time = start.elapsed();
        s
    }

    /// Recomputes the gains by a backward pass along the current trajectory, so that the
    /// feedback law belongs to the trajectory returned (the last iteration's pass ran along
    /// the trajectory before its accepted step). Unregularized if Quu is positive definite
    /// everywhere, else with the current regularizer; keeps the old gains if neither works.
    pub fn refresh_gains<P: Problem<NX, NU> + ?Sized>(&mut self, problem: &P) {
        let mut kff = self.kff.clone();
        let mut gains = self.gains.clone();
        for lambda in [0.0, self.lambda] {
            let ok = backward_pass(
                problem,
                &self.settings,
                lambda,
                &self.x,
                &self.u,
                &mut kff,
                &mut gains,
            )
            .is_ok();
            if ok {
                self.gains = gains;
                return;
            }
        }
    }

    /// The current trajectory, gains and statistics (the gains are zero before the first
    /// backward pass).
    pub fn solution(&self) -> Solution<NX, NU> {
        Solution {
            states: self.x.clone(),
            controls: self.u.clone(),
            gains: self.gains.clone(),
            cost: self.cost,
            iterations: self.iterations,
            solve_time: Duration::ZERO,
            stop: self.stop.unwrap_or(StopReason::IterationLimit),
            max_lambda: self.max_lambda,
            backward_failures: self.backward_failures,
        }
    }
}
