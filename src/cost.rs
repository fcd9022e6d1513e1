//! The swing (eq. 21) and swing-up (eqs. 22, 23) costs (docs/model.md §7).
//!
//! Both are one quadratic form:
//! ```text
//! J = sum_{k<N} dt (wp_run e_k^2 + wv_run ev_k^2 + w_pn tau_p^2 + w_m tau_m^2 + w_u u1^2
//!                   + w_d min(theta, 0)^2)
//!     + wp_term e_N^2 + wv_term ev_N^2
//! ```
//! with `e = theta - theta_ref(t_k)`, `ev = theta_dot - theta_dot_ref(t_k)`. The swing puts its
//! tracking weights in the running term; the swing-up puts them in the terminal term.

use crate::model::{Control, State};
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The cost weights of a task (docs/model.md §7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Angle error weight w_p [1/rad^2].
    pub w_p: f64,
    /// Velocity error weight w_v [s^2/rad^2].
    pub w_v: f64,
    /// PAM torque weight w_pn [1/(N m)^2].
    pub w_pn: f64,
    /// Motor torque weight w_m [1/(N m)^2].
    pub w_m: f64,
    /// Valve step weight w_u (not in the paper; keeps Quu positive definite).
    #[serde(default = "default_w_u")]
    pub w_u: f64,
    /// Swing-up penalty on negative angles w_d [1/rad^2] (not given in the paper).
    #[serde(default)]
    pub w_d: f64,
}

fn default_w_u() -> f64 {
    1e-6
}

/// First and second derivatives of one running cost term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunningDerivs {
    pub lx: Vector3<f64>,
    pub lu: Vector2<f64>,
    pub lxx: Matrix3<f64>,
    pub luu: Matrix2<f64>,
    pub lux: Matrix2x3<f64>,
}

/// The running cost's derivatives with the (diagonal) Hessians as vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiagonalDerivs {
    pub lx: Vector3<f64>,
    pub lu: Vector2<f64>,
    pub lxx: Vector3<f64>,
    pub luu: Vector2<f64>,
}

/// The quadratic tracking cost, with its reference sampled at t_k = k dt.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingCost {
    dt: f64,
    run_p: f64,
    run_v: f64,
    term_p: f64,
    term_v: f64,
    w_pn: f64,
    w_m: f64,
    w_u: f64,
    w_d: f64,
    /// `(theta_ref, theta_dot_ref)` at k = 0..=N.
    reference: Vec<(f64, f64)>,
}

impl TrackingCost {
    /// Eq. (21): tracking the sinusoid `offset + amplitude sin(2 pi f t)` over `n` steps.
    pub fn swing(
        weights: &Weights,
        dt: f64,
        n: usize,
        offset: f64,
        amplitude: f64,
        freq: f64,
    ) -> Self {
        let w = 2.0 * std::f64::consts::PI * freq;
        let reference = (0..=n)
            .map(|k| {
                let t = k as f64 * dt;
                (
                    offset + amplitude * (w * t).sin(),
                    amplitude * w * (w * t).cos(),
                )
            })
            .collect();
        Self::tracking(weights, dt, reference)
    }

    /// Eq. (21)'s running tracking of any sampled reference (`n + 1` samples, k = 0..=N):
    /// a swing with its lead-in and end (docs/model.md §12).
    pub fn tracking(weights: &Weights, dt: f64, reference: Vec<(f64, f64)>) -> Self {
        assert!(reference.len() >= 2, "a reference of at least one step");
        Self {
            dt,
            run_p: weights.w_p,
            run_v: weights.w_v,
            term_p: 0.0,
            term_v: 0.0,
            w_pn: weights.w_pn,
            w_m: weights.w_m,
            w_u: weights.w_u,
            w_d: weights.w_d,
            reference,
        }
    }

    /// Eqs. (22), (23): reach `(angle, velocity)` at the end of `n` steps.
    pub fn swing_up(weights: &Weights, dt: f64, n: usize, angle: f64, velocity: f64) -> Self {
        Self {
            dt,
            run_p: 0.0,
            run_v: 0.0,
            term_p: weights.w_p,
            term_v: weights.w_v,
            w_pn: weights.w_pn,
            w_m: weights.w_m,
            w_u: weights.w_u,
            w_d: weights.w_d,
            reference: vec![(angle, velocity); n + 1],
        }
    }

    /// The number of running steps N.
    pub fn horizon(&self) -> usize {
        self.reference.len() - 1
    }

    /// `(theta_ref, theta_dot_ref)` at step k (0..=N).
    pub fn reference(&self, k: usize) -> (f64, f64) {
        self.reference[k]
    }

    /// The running cost of step k.
    #[inline]
    pub fn running(&self, k: usize, x: &State, u: &Control) -> f64 {
        let (r, rv) = self.reference[k];
        let (e, ev) = (x[0] - r, x[1] - rv);
        let neg = x[0].min(0.0);
        self.dt
            * (self.run_p * e * e
                + self.run_v * ev * ev
                + self.w_pn * x[2] * x[2]
                + self.w_m * u[1] * u[1]
                + self.w_u * u[0] * u[0]
                + self.w_d * neg * neg)
    }

    /// Derivatives of the running cost of step k.
    #[inline]
    pub fn running_derivs(&self, k: usize, x: &State, u: &Control) -> RunningDerivs {
        let d = self.running_derivs_diagonal(k, x, u);
        RunningDerivs {
            lx: d.lx,
            lu: d.lu,
            lxx: Matrix3::from_diagonal(&d.lxx),
            luu: Matrix2::from_diagonal(&d.luu),
            lux: Matrix2x3::zeros(),
        }
    }

    /// The same, with the Hessians as their diagonals (they are diagonal, and `lux` is 0).
    #[inline]
    pub fn running_derivs_diagonal(&self, k: usize, x: &State, u: &Control) -> DiagonalDerivs {
        let (r, rv) = self.reference[k];
        let dt2 = 2.0 * self.dt;
        let wd = if x[0] < 0.0 { self.w_d } else { 0.0 };
        DiagonalDerivs {
            lx: Vector3::new(
                dt2 * (self.run_p * (x[0] - r) + wd * x[0]),
                dt2 * self.run_v * (x[1] - rv),
                dt2 * self.w_pn * x[2],
            ),
            lu: Vector2::new(dt2 * self.w_u * u[0], dt2 * self.w_m * u[1]),
            lxx: Vector3::new(dt2 * (self.run_p + wd), dt2 * self.run_v, dt2 * self.w_pn),
            luu: Vector2::new(dt2 * self.w_u, dt2 * self.w_m),
        }
    }

    /// The terminal cost at x_N.
    #[inline]
    pub fn terminal(&self, x: &State) -> f64 {
        self.terminal_at(self.horizon(), x)
    }

    /// The terminal cost with the reference of step k (a receding window's end).
    #[inline]
    pub fn terminal_at(&self, k: usize, x: &State) -> f64 {
        let (r, rv) = self.reference[k];
        let (e, ev) = (x[0] - r, x[1] - rv);
        self.term_p * e * e + self.term_v * ev * ev
    }

    /// Gradient and Hessian of the terminal cost.
    #[inline]
    pub fn terminal_derivs(&self, x: &State) -> (Vector3<f64>, Matrix3<f64>) {
        self.terminal_derivs_at(self.horizon(), x)
    }

    /// The same with the reference of step k.
    #[inline]
    pub fn terminal_derivs_at(&self, k: usize, x: &State) -> (Vector3<f64>, Matrix3<f64>) {
        let (r, rv) = self.reference[k];
        (
            Vector3::new(
                2.0 * self.term_p * (x[0] - r),
                2.0 * self.term_v * (x[1] - rv),
                0.0,
            ),
            Matrix3::from_diagonal(&Vector3::new(2.0 * self.term_p, 2.0 * self.term_v, 0.0)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn weights() -> Weights {
        Weights {
            w_p: 3.0,
            w_v: 0.5,
            w_pn: 0.1,
            w_m: 2.0,
            w_u: 0.01,
            w_d: 7.0,
        }
    }

    fn check_fd(c: &TrackingCost, k: usize, x: State, u: Control) {
        let d = c.running_derivs(k, &x, &u);
        let h = 1e-5;
        for i in 0..3 {
            let mut e = State::zeros();
            e[i] = h;
            let g = (c.running(k, &(x + e), &u) - c.running(k, &(x - e), &u)) / (2.0 * h);
            assert!((g - d.lx[i]).abs() < 1e-7, "lx[{i}] {g} {}", d.lx[i]);
            let gp = c.running_derivs(k, &(x + e), &u).lx;
            let gm = c.running_derivs(k, &(x - e), &u).lx;
            let col = (gp - gm) / (2.0 * h);
            assert!((col - d.lxx.column(i)).norm() < 1e-6);
        }
        for i in 0..2 {
            let mut e = Control::zeros();
            e[i] = h;
            let g = (c.running(k, &x, &(u + e)) - c.running(k, &x, &(u - e))) / (2.0 * h);
            assert!((g - d.lu[i]).abs() < 1e-7);
            let gp = c.running_derivs(k, &x, &(u + e)).lu;
            let gm = c.running_derivs(k, &x, &(u - e)).lu;
            assert!(((gp - gm) / (2.0 * h) - d.luu.column(i)).norm() < 1e-6);
        }
        let (lx, lxx) = c.terminal_derivs(&x);
        for i in 0..3 {
            let mut e = State::zeros();
            e[i] = h;
            let g = (c.terminal(&(x + e)) - c.terminal(&(x - e))) / (2.0 * h);
            assert!((g - lx[i]).abs() < 1e-6);
            let col = (c.terminal_derivs(&(x + e)).0 - c.terminal_derivs(&(x - e)).0) / (2.0 * h);
            assert!((col - lxx.column(i)).norm() < 1e-6);
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let sw = TrackingCost::swing(&weights(), 0.004, 100, 0.644, 0.25, 2.0);
        let up = TrackingCost::swing_up(&weights(), 0.004, 100, 3.0, 0.0);
        for c in [&sw, &up] {
            check_fd(c, 17, State::new(0.7, -0.3, 12.0), Control::new(2.0, -1.0));
            check_fd(c, 3, State::new(-0.2, 0.3, 1.0), Control::new(-2.0, 4.0));
        }
    }

    #[test]
    fn swing_reference_is_the_sinusoid() {
        let c = TrackingCost::swing(&weights(), 0.004, 250, 0.644, 0.25, 0.5);
        let (r, rv) = c.reference(125); // t = 0.5 s: a quarter period
        assert!((r - (0.644 + 0.25)).abs() < 1e-12);
        assert!(rv.abs() < 1e-12);
        assert_eq!(c.horizon(), 250);
    }
}
