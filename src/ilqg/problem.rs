//! The optimal control problem as the solver sees it.

use nalgebra::{SMatrix, SVector};

/// Box bounds on the controls at one state, with their gradients in x. The gradients give a
/// clamped control its feedback row (docs/model.md §8): a control held at a state-dependent bound
/// follows the bound, `du = d_bound/dx dx`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds<const NX: usize, const NU: usize> {
    pub lower: SVector<f64, NU>,
    pub upper: SVector<f64, NU>,
    pub d_lower: SMatrix<f64, NU, NX>,
    pub d_upper: SMatrix<f64, NU, NX>,
}

impl<const NX: usize, const NU: usize> Bounds<NX, NU> {
    /// Clamps `u` into the box.
    #[inline]
    pub fn clamp(&self, u: &SVector<f64, NU>) -> SVector<f64, NU> {
        SVector::from_fn(|i, _| u[i].clamp(self.lower[i], self.upper[i]))
    }

    /// Constant bounds (zero gradients).
    pub fn constant(lower: SVector<f64, NU>, upper: SVector<f64, NU>) -> Self {
        Self {
            lower,
            upper,
            d_lower: SMatrix::zeros(),
            d_upper: SMatrix::zeros(),
        }
    }
}

/// The dynamics Jacobians and the running cost's derivatives at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepDerivs<const NX: usize, const NU: usize> {
    pub fx: SMatrix<f64, NX, NX>,
    pub fu: SMatrix<f64, NX, NU>,
    pub lx: SVector<f64, NX>,
    pub lu: SVector<f64, NU>,
    pub lxx: SMatrix<f64, NX, NX>,
    pub luu: SMatrix<f64, NU, NU>,
    pub lux: SMatrix<f64, NU, NX>,
}

/// A discrete-time optimal control problem over `horizon()` steps:
/// minimise `sum_k l(k, x_k, u_k) + l_f(x_N)` subject to `x_{k+1} = f(k, x_k, u_k)`,
/// `x_0 = initial_state()`, and `u_k` inside `bounds(k, x_k)`.
pub trait Problem<const NX: usize, const NU: usize> {
    /// N, the number of control steps.
    fn horizon(&self) -> usize;
    /// x_0.
    fn initial_state(&self) -> SVector<f64, NX>;
    /// `f(k, x, u)`.
    fn step(&self, k: usize, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX>;
    /// `l(k, x, u)`.
    fn running_cost(&self, k: usize, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> f64;
    /// `l_f(x_N)`.
    fn terminal_cost(&self, x: &SVector<f64, NX>) -> f64;
    /// Jacobians of f and derivatives of l at step k.
    fn derivatives(
        &self,
        k: usize,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> StepDerivs<NX, NU>;
    /// Gradient and Hessian of `l_f`.
    fn terminal_derivatives(
        &self,
        x: &SVector<f64, NX>,
    ) -> (SVector<f64, NX>, SMatrix<f64, NX, NX>);
    /// The control box at step k and state x.
    fn bounds(&self, k: usize, x: &SVector<f64, NX>) -> Bounds<NX, NU>;
}
