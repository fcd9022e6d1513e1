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

fn check_initial_state<P, const NX: usize, const NU: usize>(problem: &P) -> Result<(), SolveError>
where
    P: Problem<NX, NU> + ?Sized,
{
    let x0 = problem.initial_state();
    if x0.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(SolveError::NonFiniteInitialState(
            x0.iter().copied().collect(),
        ))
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
    /// Scratch for [`Solver::refresh_gains`], so that it allocates nothing either.
    kff_scratch: Vec<SVector<f64, NU>>,
    gains_scratch: Vec<SMatrix<f64, NU, NX>>,
    /// Whether `gains` came from an unregularized pass along the current trajectory.
    gains_fresh: bool,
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
        let mut s = Self {
            settings,
            x: vec![],
            u: vec![],
            x_new: vec![],
            u_new: vec![],
            kff: vec![],
            gains: vec![],
            kff_scratch: vec![],
            gains_scratch: vec![],
            gains_fresh: false,
            cost: f64::INFINITY,
            lambda: settings.lambda_init,
            dlambda: 1.0,
            iterations: 0,
            max_lambda: settings.lambda_init,
            backward_failures: 0,
            stop: None,
        };
        s.reset(problem, initial_controls)?;
        Ok(s)
    }

    /// Starts over on `problem` from `initial_controls`, reusing the buffers (they grow only
    /// if the horizon does): the regularizer, the counters and the stop are reset.
    pub fn reset<P: Problem<NX, NU> + ?Sized>(
        &mut self,
        problem: &P,
        initial_controls: &[SVector<f64, NU>],
    ) -> Result<(), SolveError> {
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
        check_initial_state(problem)?;
        self.resize(n);
        self.u.copy_from_slice(initial_controls);
        self.kff.iter_mut().for_each(|k| *k = SVector::zeros());
        self.gains.iter_mut().for_each(|g| *g = SMatrix::zeros());
        let cost = rollout_open_loop(problem, &mut self.u, &mut self.x);
        if !cost.is_finite() {
            return Err(SolveError::NonFiniteInitialCost);
        }
        self.cost = cost;
        self.lambda = self.settings.lambda_init;
        self.dlambda = 1.0;
        self.max_lambda = self.lambda;
        self.restart_counters();
        Ok(())
    }

    fn resize(&mut self, n: usize) {
        self.x.resize(n + 1, SVector::zeros());
        self.x_new.resize(n + 1, SVector::zeros());
        self.u.resize(n, SVector::zeros());
        self.u_new.resize(n, SVector::zeros());
        self.kff.resize(n, SVector::zeros());
        self.gains.resize(n, SMatrix::zeros());
        self.kff_scratch.resize(n, SVector::zeros());
        self.gains_scratch.resize(n, SMatrix::zeros());
    }

    fn restart_counters(&mut self) {
        self.gains_fresh = false;
        self.iterations = 0;
        self.backward_failures = 0;
        self.stop = None;
    }

    /// Moves the trajectory, the feed-forward steps and the gains `steps` steps earlier (the
    /// time shift of a receding horizon), repeating the last entry at the end. Allocates
    /// nothing; follow it with [`Solver::warm_start`] from the new initial state.
    pub fn shift(&mut self, steps: usize) {
        fn shift_slice<T: Copy>(v: &mut [T], steps: usize) {
            let n = v.len();
            if n == 0 || steps == 0 {
                return;
            }
            let s = steps.min(n - 1);
            v.copy_within(s.., 0);
            let last = v[n - 1 - s];
            v[n - s..].iter_mut().for_each(|e| *e = last);
        }
        self.gains_fresh = false;
        shift_slice(&mut self.x, steps);
        shift_slice(&mut self.u, steps);
        shift_slice(&mut self.kff, steps);
        shift_slice(&mut self.gains, steps);
    }

    /// Re-rolls the current law, `u = u_k + K_k (x - x_k)`, from `problem`'s initial state
    /// (which may have moved): the warm start of a receding-horizon cycle, after
    /// [`Solver::shift`]. The horizon must not change. The iteration count and the stop are
    /// reset so that [`Solver::iterate`] can go on; the regularizer is kept. If the re-rolled
    /// law diverges, the open-loop controls are rolled out instead.
    pub fn warm_start<P: Problem<NX, NU> + ?Sized>(
        &mut self,
        problem: &P,
    ) -> Result<(), SolveError> {
        let n = problem.horizon();
        if n != self.u.len() {
            return Err(SolveError::InitialControlsLength {
                given: self.u.len(),
                horizon: n,
            });
        }
        check_initial_state(problem)?;
        let zeros = &mut self.kff_scratch;
        zeros.iter_mut().for_each(|k| *k = SVector::zeros());
        let mut cost = rollout_with_law(
            problem,
            0.0,
            &self.x,
            &self.u,
            zeros,
            &self.gains,
            &mut self.x_new,
            &mut self.u_new,
        );
        if cost.is_finite() {
            std::mem::swap(&mut self.x, &mut self.x_new);
            std::mem::swap(&mut self.u, &mut self.u_new);
        } else {
            cost = rollout_open_loop(problem, &mut self.u, &mut self.x);
        }
        if !cost.is_finite() {
            return Err(SolveError::NonFiniteInitialCost);
        }
        self.cost = cost;
        self.lambda = self.lambda.min(self.settings.lambda_init);
        self.restart_counters();
        Ok(())
    }

    /// The trajectory `x_0 .. x_N`.
    pub fn states(&self) -> &[SVector<f64, NX>] {
        &self.x
    }

    /// The controls `u_0 .. u_{N-1}`.
    pub fn controls(&self) -> &[SVector<f64, NU>] {
        &self.u
    }

    /// The feedback gains (zero before the first backward pass).
    pub fn gains(&self) -> &[SMatrix<f64, NU, NX>] {
        &self.gains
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
                    // Unregularized gains along the trajectory held now: what
                    // `refresh_gains` would compute, until a step is accepted.
                    self.gains_fresh = lambda_used == 0.0;
                    break r;
                }
                Err(_) => {
                    // The failed pass overwrote part of the gains.
                    self.gains_fresh = false;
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
                self.gains_fresh = false;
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
        progress: impl FnMut(&IterationInfo),
    ) -> Solution<NX, NU> {
        let start = Instant::now();
        self.solve_in_place(problem, progress);
        let mut s = self.solution();
        s.solve_time = start.elapsed();
        s
    }

    /// [`Solver::solve`] without copying the result out (read it through
    /// [`Solver::states`], [`Solver::controls`] and [`Solver::gains`]); allocates nothing.
    /// Returns the iterations run and the cost.
    pub fn solve_in_place<P: Problem<NX, NU> + ?Sized>(
        &mut self,
        problem: &P,
        mut progress: impl FnMut(&IterationInfo),
    ) -> (usize, f64) {
        while self.stop.is_none() {
            let info = self.iterate(problem);
            progress(&info);
        }
        self.refresh_gains(problem);
        (self.iterations, self.cost)
    }

    /// Recomputes the gains by a backward pass along the current trajectory, so that the
    /// feedback law belongs to the trajectory returned (the last iteration's pass ran along
    /// the trajectory before its accepted step). Unregularized if Quu is positive definite
    /// everywhere, else with the current regularizer; keeps the old gains if neither works.
    pub fn refresh_gains<P: Problem<NX, NU> + ?Sized>(&mut self, problem: &P) {
        if self.gains_fresh {
            return;
        }
        for lambda in [0.0, self.lambda] {
            self.kff_scratch.copy_from_slice(&self.kff);
            let ok = backward_pass(
                problem,
                &self.settings,
                lambda,
                &self.x,
                &self.u,
                &mut self.kff_scratch,
                &mut self.gains_scratch,
            )
            .is_ok();
            if ok {
                std::mem::swap(&mut self.gains, &mut self.gains_scratch);
                self.gains_fresh = lambda == 0.0;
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
