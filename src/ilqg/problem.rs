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

/// The quadratic expansion of `Q(dx, du) = l(x + dx, u + du) + V'(f(x + dx, u + du))` at one
/// step (eqs. 14, 15), given the next step's cost-to-go `(vx, vxx)`; with `fu' fu` and
/// `fu' fx` for the state regularization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QExpansion<const NX: usize, const NU: usize> {
    pub qx: SVector<f64, NX>,
    pub qu: SVector<f64, NU>,
    pub qxx: SMatrix<f64, NX, NX>,
    pub quu: SMatrix<f64, NU, NU>,
    pub qux: SMatrix<f64, NU, NX>,
    pub fu_fu: SMatrix<f64, NU, NU>,
    pub fu_fx: SMatrix<f64, NU, NX>,
}

impl<const NX: usize, const NU: usize> QExpansion<NX, NU> {
    /// The expansion from dense Jacobians and cost derivatives: what any problem can use.
    #[inline]
    pub fn dense(
        d: &StepDerivs<NX, NU>,
        vx: &SVector<f64, NX>,
        vxx: &SMatrix<f64, NX, NX>,
    ) -> Self {
        use super::small::{mul, tr_mul};
        let vxx_fx = mul(vxx, &d.fx);
        let vxx_fu = mul(vxx, &d.fu);
        Self {
            qx: d.lx + tr_mul(&d.fx, vx),
            qu: d.lu + tr_mul(&d.fu, vx),
            qxx: d.lxx + tr_mul(&d.fx, &vxx_fx),
            quu: d.luu + tr_mul(&d.fu, &vxx_fu),
            qux: d.lux + tr_mul(&d.fu, &vxx_fx),
            fu_fu: tr_mul(&d.fu, &d.fu),
            fu_fx: tr_mul(&d.fu, &d.fx),
        }
    }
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

    /// What step k gives `Q`'s expansion that does not depend on the cost-to-go: the
    /// Jacobians and cost derivatives, or only their varying entries. The backward pass
    /// computes step k-1's while it works through step k, so that this work (and its calls
    /// into libm) runs beside the pass's serial chain instead of inside it.
    type Linearization: Copy;

    /// Step k's [`Problem::Linearization`] at `(x, u)`.
    fn linearize(
        &self,
        k: usize,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> Self::Linearization;

    /// `Q`'s expansion from a step's linearization and the next cost-to-go. A problem with
    /// dense Jacobians returns [`QExpansion::dense`]; one whose Jacobians are mostly zeros and
    /// ones writes the products out (the backward pass's hot path).
    fn q_expansion(
        &self,
        lin: &Self::Linearization,
        vx: &SVector<f64, NX>,
        vxx: &SMatrix<f64, NX, NX>,
    ) -> QExpansion<NX, NU>;

    /// The control box `(lower, upper)` at step k and state x, without the gradients of
    /// [`Problem::bounds`] (which the backward pass needs only where a control is clamped).
    #[inline]
    fn control_box(&self, k: usize, x: &SVector<f64, NX>) -> (SVector<f64, NU>, SVector<f64, NU>) {
        let b = self.bounds(k, x);
        (b.lower, b.upper)
    }

    /// `u` clamped into the box at step k and state x.
    #[inline]
    fn clamp_control(
        &self,
        k: usize,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> SVector<f64, NU> {
        let (lower, upper) = self.control_box(k, x);
        SVector::from_fn(|i, _| u[i].clamp(lower[i], upper[i]))
    }
}
