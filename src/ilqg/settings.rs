//! Solver settings, each with a documented default.

use serde::{Deserialize, Serialize};

/// Where the Levenberg-Marquardt term is added.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Regularization {
    /// `Quu + lambda I` (control space).
    #[default]
    Control,
    /// `fu' (Vxx + lambda I) fu` (state space, Tassa et al. 2012): invariant to control scaling.
    State,
}

/// The feedback row a control gets while it is held at a bound (docs/model.md §8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BoundFeedback {
    /// The bound's own gradient in x: the control follows a state-dependent bound.
    #[default]
    FollowBound,
    /// A zero row, as constant-box DDP does (kept for comparison).
    Zero,
}

/// iLQG settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Most iterations (accepted or not). Default 500.
    pub max_iterations: usize,
    /// Initial regularizer. Default 1.
    pub lambda_init: f64,
    /// Below this the regularizer is set to 0 ("at its minimum"). Default 1e-6.
    pub lambda_min: f64,
    /// Above this the solver stops. Default 1e10.
    pub lambda_max: f64,
    /// Multiplicative step of the regularizer update. Default 1.6.
    pub lambda_factor: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction of it while the
    /// regularizer is at its minimum, or when the backward pass predicts less. Default 1e-6.
    pub tol_cost: f64,
    /// Stop when the mean relative feed-forward step `max_i |k_i| / (|u_i| + 1)` is below
    /// this while the regularizer is small. Default 1e-5.
    pub tol_grad: f64,
    /// Number of line-search step sizes, from 1 down to `line_search_min`. Default 11.
    pub line_search_steps: usize,
    /// Smallest line-search step. Default 1e-3.
    pub line_search_min: f64,
    /// Smallest accepted ratio of actual to expected cost reduction. Default 0.
    pub min_reduction_ratio: f64,
    /// An accepted step at least this long lowers the regularizer. Default 0.5.
    pub step_lower_lambda: f64,
    /// An accepted step at most this long raises it (the quadratic model was poor: too little
    /// damping). Between the two thresholds it stays. Default 0.01 (as crocoddyl).
    pub step_raise_lambda: f64,
    /// Where the regularizer acts. Default control space.
    pub regularization: Regularization,
    /// Feedback rows of clamped controls. Default: follow the bound.
    pub bound_feedback: BoundFeedback,
    /// Most projected-Newton iterations of one box-QP. Default 50.
    pub boxqp_max_iterations: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            max_iterations: 500,
            lambda_init: 1.0,
            lambda_min: 1e-6,
            lambda_max: 1e10,
            lambda_factor: 1.6,
            tol_cost: 1e-6,
            tol_grad: 1e-5,
            line_search_steps: 11,
            line_search_min: 1e-3,
            min_reduction_ratio: 0.0,
            step_lower_lambda: 0.5,
            step_raise_lambda: 0.01,
            regularization: Regularization::Control,
            bound_feedback: BoundFeedback::FollowBound,
            boxqp_max_iterations: 50,
        }
    }
}

/// A setting that is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("solver setting `{key}` = {value} is out of range: must be {allowed}")]
pub struct SettingsError {
    pub key: &'static str,
    pub value: f64,
    pub allowed: &'static str,
}

impl Settings {
    /// Checks every setting, naming the first bad one.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let bad = |key, value: f64, allowed| {
            Err(SettingsError {
                key,
                value,
                allowed,
            })
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, ">= 1");
        }
        if !(self.lambda_min > 0.0 && self.lambda_min.is_finite()) {
            return bad("lambda_min", self.lambda_min, "finite and > 0");
        }
        if !(self.lambda_max > self.lambda_min && self.lambda_max.is_finite()) {
            return bad("lambda_max", self.lambda_max, "finite and > lambda_min");
        }
        if !(self.lambda_init >= 0.0 && self.lambda_init <= self.lambda_max) {
            return bad("lambda_init", self.lambda_init, "in [0, lambda_max]");
        }
        if !(self.lambda_factor > 1.0 && self.lambda_factor.is_finite()) {
            return bad("lambda_factor", self.lambda_factor, "finite and > 1");
        }
        if !(self.tol_cost >= 0.0 && self.tol_cost.is_finite()) {
            return bad("tol_cost", self.tol_cost, "finite and >= 0");
        }
        if !(self.tol_grad >= 0.0 && self.tol_grad.is_finite()) {
            return bad("tol_grad", self.tol_grad, "finite and >= 0");
        }
        if self.line_search_steps < 1 {
            return bad("line_search_steps", 0.0, ">= 1");
        }
        if !(self.line_search_min > 0.0 && self.line_search_min <= 1.0) {
            return bad("line_search_min", self.line_search_min, "in (0, 1]");
        }
        if !self.min_reduction_ratio.is_finite() || self.min_reduction_ratio < 0.0 {
            return bad(
                "min_reduction_ratio",
                self.min_reduction_ratio,
                "finite and >= 0",
            );
        }
        if !(self.step_lower_lambda > 0.0 && self.step_lower_lambda <= 1.0) {
            return bad("step_lower_lambda", self.step_lower_lambda, "in (0, 1]");
        }
        if !(self.step_raise_lambda >= 0.0 && self.step_raise_lambda < self.step_lower_lambda) {
            return bad(
                "step_raise_lambda",
                self.step_raise_lambda,
                "in [0, step_lower_lambda)",
            );
        }
        if self.boxqp_max_iterations == 0 {
            return bad("boxqp_max_iterations", 0.0, ">= 1");
        }
        Ok(())
    }

    /// The i-th line-search step size: `line_search_min^(i / (steps - 1))`.
    #[inline]
    pub fn step_size(&self, i: usize) -> f64 {
        if self.line_search_steps <= 1 {
            1.0
        } else {
            self.line_search_min
                .powf(i as f64 / (self.line_search_steps - 1) as f64)
        }
    }
}
