//! Control-limited iLQG (docs/model.md §8; Tassa, Mansard and Todorov, "Control-limited
//! differential dynamic programming", 2014), on fixed-size nalgebra types.
//!
//! - [`problem`]: what the solver sees (dynamics, costs, state-dependent control bounds).
//! - [`settings`]: every knob, with documented defaults.
//! - [`boxqp`]: the projected-Newton box-constrained QP of the backward pass.
//! - [`backward`]: the backward pass (control law and cost-to-go, eqs. 14, 15).
//! - [`rollout`]: the forward pass (rollout under the new law, for the line search).
//! - [`solver`]: the loop: backward pass, line search, Levenberg-Marquardt regularizer, stop.
//! - [`policy`]: what a controller needs, `u = u_nom(k) + K(k) (x - x_nom(k))`.

pub mod backward;
pub mod boxqp;
pub mod policy;
pub mod problem;
pub mod rollout;
pub mod settings;
mod small;
pub mod solver;

pub use policy::Policy;
pub use problem::{Bounds, Problem, QExpansion, StepDerivs};
pub use settings::{BoundFeedback, Regularization, Settings};
pub use solver::{IterationInfo, Solution, SolveError, Solver, StopReason};
