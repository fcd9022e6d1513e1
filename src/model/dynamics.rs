//! The planner's discrete dynamics, eq. (12) (docs/model.md §6), with analytic derivatives.
//!
//! ```text
//! d[k]           = sat(tau_p[k] + beta*u1[k], theta[k])
//! theta[k+1]     = theta[k] + dt * theta_dot[k]
//! theta_dot[k+1] = theta_dot[k] + dt/I * (d[k] + tau_m[k] - mu*theta_dot[k] - m g l sin(theta[k]))
//! tau_p[k+1]     = tau_p[k] + beta * u1[k]
//! ```

use super::limits::{Saturated, TorqueLimits};
use super::params::{ModelParams, PamTorqueTiming};
use super::{Control, State};
use nalgebra::{Matrix3, Matrix3x2, RowVector3};

/// The bounds on the valve step u1 at a state, with their gradients in x (docs/model.md §4):
/// `-tau_p <= u1 <= tau_max(theta) - tau_p`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveStepBounds {
    pub lower: f64,
    pub upper: f64,
    pub d_lower: RowVector3<f64>,
    pub d_upper: RowVector3<f64>,
}

/// The Jacobians of eq. (12), of which only four entries vary:
/// ```text
/// df/dx = [1  dt 0]     df/du = [0    0]
///         [a  b  c]             [d    k]
///         [0  0  1]             [beta 0]
/// ```
/// with `k = dt/I`, `b = 1 - k mu`, `a = k (dsat/dtheta + m g l cos theta)`, `c = k dsat/dtau`
/// and `d = c beta` (0 when the PAM torque of step k is the one before the valve update).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JacobianEntries {
    pub dt: f64,
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub k: f64,
    pub beta: f64,
}

impl JacobianEntries {
    /// The dense `df/dx`.
    pub fn fx(&self) -> Matrix3<f64> {
        Matrix3::new(1.0, self.dt, 0.0, self.a, self.b, self.c, 0.0, 0.0, 1.0)
    }

    /// The dense `df/du`.
    pub fn fu(&self) -> Matrix3x2<f64> {
        Matrix3x2::new(0.0, 0.0, self.d, self.k, self.beta, 0.0)
    }
}

/// Eq. (12) for one parameter set; cheap to copy, allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridDynamics {
    dt: f64,
    dt_over_i: f64,
    friction: f64,
    gravity_coef: f64,
    beta: f64,
    after_update: bool,
    limits: TorqueLimits,
}

impl HybridDynamics {
    /// Builds the dynamics; `params` is assumed validated.
    pub fn new(params: &ModelParams) -> Self {
        Self {
            dt: params.dt,
            dt_over_i: params.dt / params.arm.inertia,
            friction: params.arm.friction,
            gravity_coef: params.gravity_sign() * params.mgl(),
            beta: super::valve::beta(params),
            after_update: params.conventions.pam_torque_timing == PamTorqueTiming::AfterValveUpdate,
            limits: TorqueLimits::new(&params.limits),
        }
    }

    /// The sampling time [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The valve lag factor beta.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// The PAM torque limits.
    pub fn limits(&self) -> &TorqueLimits {
        &self.limits
    }

    #[inline]
    fn saturated(&self, x: &State, u: &Control) -> Saturated {
        let commanded = if self.after_update {
            x[2] + self.beta * u[0]
        } else {
            x[2]
        };
        self.limits.saturate(commanded, x[0])
    }

    /// The PAM torque delivered to the joint during step k, `d[k]`.
    #[inline]
    pub fn delivered_pam_torque(&self, x: &State, u: &Control) -> f64 {
        self.saturated(x, u).value
    }

    /// `x[k+1] = f(x[k], u[k])`.
    #[inline]
    pub fn step(&self, x: &State, u: &Control) -> State {
        let d = self.saturated(x, u).value;
        let accel = d + u[1] - self.friction * x[1] + self.gravity_coef * x[0].sin();
        State::new(
            x[0] + self.dt * x[1],
            x[1] + self.dt_over_i * accel,
            x[2] + self.beta * u[0],
        )
    }

    /// `x[k+1]` and the Jacobians `(df/dx, df/du)` at `(x, u)`; piecewise where sat clips.
    #[inline]
    pub fn step_with_jacobians(
        &self,
        x: &State,
        u: &Control,
    ) -> (State, Matrix3<f64>, Matrix3x2<f64>) {
        let (fx, fu) = self.jacobians(x, u);
        (self.step(x, u), fx, fu)
    }

    /// The entries of the Jacobians that depend on `(x, u)`; the rest are constants
    /// (see [`JacobianEntries`]). Piecewise where sat clips.
    #[inline]
    pub fn jacobian_entries(&self, x: &State, u: &Control) -> JacobianEntries {
        let s = self.saturated(x, u);
        let k = self.dt_over_i;
        JacobianEntries {
            dt: self.dt,
            a: k * (s.d_theta + self.gravity_coef * x[0].cos()),
            b: 1.0 - k * self.friction,
            c: k * s.d_tau,
            d: if self.after_update {
                k * s.d_tau * self.beta
            } else {
                0.0
            },
            k,
            beta: self.beta,
        }
    }

    /// The Jacobians `(df/dx, df/du)` at `(x, u)`; piecewise where sat clips.
    #[inline]
    pub fn jacobians(&self, x: &State, u: &Control) -> (Matrix3<f64>, Matrix3x2<f64>) {
        let e = self.jacobian_entries(x, u);
        (e.fx(), e.fu())
    }

    /// The valve-step bounds without their gradients: `(lower, upper)`.
    #[inline]
    pub fn valve_step_range(&self, x: &State) -> (f64, f64) {
        let (upper_target, _) = self.limits.target_upper(x[0]);
        (-x[2], upper_target - x[2])
    }

    /// The valve-step bounds at state x.
    #[inline]
    pub fn valve_step_bounds(&self, x: &State) -> ValveStepBounds {
        let (upper_target, slope) = self.limits.target_upper(x[0]);
        ValveStepBounds {
            lower: -x[2],
            upper: upper_target - x[2],
            d_lower: RowVector3::new(0.0, 0.0, -1.0),
            d_upper: RowVector3::new(slope, 0.0, -1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::{GravitySign, ModelParams};

    fn fd_jacobians(dy: &HybridDynamics, x: &State, u: &Control) -> (Matrix3<f64>, Matrix3x2<f64>) {
        let h = 1e-6;
        let mut fx = Matrix3::zeros();
        let mut fu = Matrix3x2::zeros();
        for i in 0..3 {
            let mut e = State::zeros();
            e[i] = h;
            fx.set_column(
                i,
                &((dy.step(&(x + e), u) - dy.step(&(x - e), u)) / (2.0 * h)),
            );
        }
        for i in 0..2 {
            let mut e = Control::zeros();
            e[i] = h;
            fu.set_column(
                i,
                &((dy.step(x, &(u + e)) - dy.step(x, &(u - e))) / (2.0 * h)),
            );
        }
        (fx, fu)
    }

    #[test]
    fn jacobians_match_finite_differences_in_every_regime() {
        let mut variants = vec![ModelParams::default()];
        let mut p = ModelParams::default();
        p.conventions.gravity = GravitySign::PaperPrint;
        p.conventions.pam_torque_timing = PamTorqueTiming::BeforeValveUpdate;
        variants.push(p);
        // (theta, theta_dot, tau_p, u1, tau_m): inside, clipped at tau_max, clipped at 0,
        // beyond theta_max, negative theta.
        let cases = [
            (0.644, 0.3, 16.0, 5.0, 2.0),
            (0.5, -1.0, 60.0, 400.0, -3.0),
            (0.3, 0.0, 1.0, -300.0, 0.5),
            (2.5, 2.0, 5.0, 1.0, 9.0),
            (-0.2, 0.1, 10.0, 0.0, 0.0),
        ];
        for p in variants {
            let dy = HybridDynamics::new(&p);
            for &(a, b, c, d, e) in &cases {
                let (x, u) = (State::new(a, b, c), Control::new(d, e));
                let (next, fx, fu) = dy.step_with_jacobians(&x, &u);
                assert!((next - dy.step(&x, &u)).norm() < 1e-15);
                let (nfx, nfu) = fd_jacobians(&dy, &x, &u);
                assert!((fx - nfx).norm() < 1e-7, "fx at {x:?} {u:?}:\n{fx}\n{nfx}");
                assert!((fu - nfu).norm() < 1e-7, "fu at {x:?} {u:?}:\n{fu}\n{nfu}");
            }
        }
    }

    #[test]
    fn gravity_restores_toward_hanging() {
        let dy = HybridDynamics::new(&ModelParams::default());
        let next = dy.step(&State::new(0.5, 0.0, 0.0), &Control::zeros());
        assert!(next[1] < 0.0);
    }

    #[test]
    fn bounds_gradients_match_finite_differences() {
        let dy = HybridDynamics::new(&ModelParams::default());
        let x = State::new(0.7, 0.2, 12.0);
        let b = dy.valve_step_bounds(&x);
        let h = 1e-6;
        for i in 0..3 {
            let mut e = State::zeros();
            e[i] = h;
            let (bp, bm) = (
                dy.valve_step_bounds(&(x + e)),
                dy.valve_step_bounds(&(x - e)),
            );
            assert!(((bp.lower - bm.lower) / (2.0 * h) - b.d_lower[i]).abs() < 1e-7);
            assert!(((bp.upper - bm.upper) / (2.0 * h) - b.d_upper[i]).abs() < 1e-7);
        }
    }
}
