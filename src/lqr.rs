//! Infinite-horizon discrete LQR, and the one about the upright equilibrium that stabilizes
//! the end of the swing-up (docs/model.md §9: "tau_m + tau_lqr").

use crate::model::{Control, HybridDynamics, ModelParams, State};
use nalgebra::{Matrix1, Matrix2, Matrix2x1, RowVector2, SMatrix, Vector2};

/// The Riccati iteration did not settle.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LqrError {
    #[error("the discrete Riccati iteration did not converge in {iterations} iterations (residual {residual:e}); is (A, B) stabilizable?")]
    NotConverged { iterations: usize, residual: f64 },
    #[error("R + B' P B is singular at iteration {0}")]
    Singular(usize),
    #[error("LQR weight `{key}` = {value} must be {allowed}")]
    BadWeight {
        key: &'static str,
        value: f64,
        allowed: &'static str,
    },
}

/// The solution of the discrete algebraic Riccati equation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lqr<const NX: usize, const NU: usize> {
    /// u = -K x.
    pub gain: SMatrix<f64, NU, NX>,
    /// The cost-to-go P.
    pub cost_to_go: SMatrix<f64, NX, NX>,
    pub iterations: usize,
}

/// Solves `P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA` by iterating the Riccati recursion.
pub fn dlqr<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    q: &SMatrix<f64, NX, NX>,
    r: &SMatrix<f64, NU, NU>,
) -> Result<Lqr<NX, NU>, LqrError> {
    const MAX_ITER: usize = 200_000;
    let mut p = *q;
    let mut residual = f64::INFINITY;
    for it in 0..MAX_ITER {
        let bt_p = b.transpose() * p;
        let s = r + bt_p * b;
        let s_inv = s.try_inverse().ok_or(LqrError::Singular(it))?;
        let k = s_inv * bt_p * a;
        let next = q + a.transpose() * p * (a - b * k);
        let next = (next + next.transpose()) * 0.5;
        residual = (next - p).norm() / (1.0 + next.norm());
        p = next;
        if residual < 1e-13 {
            let bt_p = b.transpose() * p;
            let gain = (r + bt_p * b).try_inverse().ok_or(LqrError::Singular(it))? * bt_p * a;
            return Ok(Lqr {
                gain,
                cost_to_go: p,
                iterations: it + 1,
            });
        }
    }
    Err(LqrError::NotConverged {
        iterations: MAX_ITER,
        residual,
    })
}

/// LQR weights for the upright stabilizer.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UprightWeights {
    /// Angle error weight [1/rad^2].
    pub q_angle: f64,
    /// Velocity error weight [s^2/rad^2].
    pub q_velocity: f64,
    /// Motor torque weight [1/(N m)^2].
    pub r_motor: f64,
}

impl Default for UprightWeights {
    fn default() -> Self {
        Self {
            q_angle: 100.0,
            q_velocity: 10.0,
            r_motor: 1.0,
        }
    }
}

/// A motor-only LQR about `theta = angle`, `theta_dot = 0`: `tau_lqr = -K [theta - angle,
/// theta_dot]`. About the upright (where the PAM delivers nothing) it stabilizes the end of
/// the swing-up; about any angle, with gravity's torque there as feed-forward, it holds the
/// arm where a plan ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UprightLqr {
    pub angle: f64,
    pub gain: RowVector2<f64>,
    pub lqr: Lqr<2, 1>,
}

impl UprightLqr {
    /// Linearizes eq. (12) at the upright (motor input only) and solves the DARE.
    pub fn new(model: &ModelParams, weights: &UprightWeights) -> Result<Self, LqrError> {
        Self::about(model, weights, std::f64::consts::PI)
    }

    /// Linearizes eq. (12) at `(angle, 0)` (motor input only, the PAM's torque held) and
    /// solves the DARE.
    pub fn about(
        model: &ModelParams,
        weights: &UprightWeights,
        angle: f64,
    ) -> Result<Self, LqrError> {
        for (key, value) in [
            ("q_angle", weights.q_angle),
            ("q_velocity", weights.q_velocity),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(LqrError::BadWeight {
                    key,
                    value,
                    allowed: "finite and >= 0",
                });
            }
        }
        if !(weights.r_motor.is_finite() && weights.r_motor > 0.0) {
            return Err(LqrError::BadWeight {
                key: "r_motor",
                value: weights.r_motor,
                allowed: "finite and > 0",
            });
        }
        let dy = HybridDynamics::new(model);
        let (_, fx, fu) = dy.step_with_jacobians(&State::new(angle, 0.0, 0.0), &Control::zeros());
        let a = Matrix2::new(fx[(0, 0)], fx[(0, 1)], fx[(1, 0)], fx[(1, 1)]);
        let b = Matrix2x1::new(fu[(0, 1)], fu[(1, 1)]);
        let q = Matrix2::from_diagonal(&Vector2::new(weights.q_angle, weights.q_velocity));
        let r = Matrix1::new(weights.r_motor);
        let lqr = dlqr(&a, &b, &q, &r)?;
        Ok(Self {
            angle,
            gain: RowVector2::new(lqr.gain[(0, 0)], lqr.gain[(0, 1)]),
            lqr,
        })
    }

    /// The stabilizing motor torque at (theta, theta_dot), the angle error wrapped to (-pi, pi].
    pub fn torque(&self, theta: f64, theta_dot: f64) -> f64 {
        let e = wrap_angle(theta - self.angle);
        -(self.gain[0] * e + self.gain[1] * theta_dot)
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor();
    if w <= -std::f64::consts::PI {
        w + two_pi
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_dare_matches_closed_form() {
        // x' = a x + b u, cost q x^2 + r u^2: P solves b^2 P^2 + (r - a^2 r - q b^2) P - q r = 0.
        let (a, b, q, r) = (1.2f64, 0.5, 2.0, 0.3);
        let l = dlqr(
            &Matrix1::new(a),
            &Matrix1::new(b),
            &Matrix1::new(q),
            &Matrix1::new(r),
        )
        .unwrap();
        let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
        let p = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        assert!(
            (l.cost_to_go[(0, 0)] - p).abs() < 1e-9,
            "{} {p}",
            l.cost_to_go[(0, 0)]
        );
        assert!((l.gain[(0, 0)] - b * p * a / (r + b * b * p)).abs() < 1e-9);
    }

    #[test]
    fn upright_lqr_is_stabilizing_and_satisfies_dare() {
        let model = ModelParams::default();
        let u = UprightLqr::new(&model, &UprightWeights::default()).unwrap();
        let dy = HybridDynamics::new(&model);
        let (_, fx, fu) = dy.step_with_jacobians(
            &State::new(std::f64::consts::PI, 0.0, 0.0),
            &Control::zeros(),
        );
        let a = Matrix2::new(fx[(0, 0)], fx[(0, 1)], fx[(1, 0)], fx[(1, 1)]);
        let b = Matrix2x1::new(fu[(0, 1)], fu[(1, 1)]);
        // The open loop is unstable (gravity pushes away from the top) ...
        let open = a
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        assert!(open > 1.0);
        // ... the closed loop is stable.
        let closed = (a - b * u.lqr.gain)
            .complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max);
        assert!(closed < 1.0, "spectral radius {closed}");
        // DARE residual.
        let p = u.lqr.cost_to_go;
        let q = Matrix2::from_diagonal(&Vector2::new(100.0, 10.0));
        let r = Matrix1::new(1.0);
        let s = (r + b.transpose() * p * b).try_inverse().unwrap();
        let res = q + a.transpose() * p * a - a.transpose() * p * b * s * b.transpose() * p * a - p;
        assert!(res.norm() < 1e-6 * p.norm(), "{res}");
    }

    #[test]
    fn upright_lqr_catches_the_arm_near_the_top_within_the_motor_limit() {
        let model = ModelParams::default();
        let u = UprightLqr::new(&model, &UprightWeights::default()).unwrap();
        let dy = HybridDynamics::new(&model);
        let mut x = State::new(std::f64::consts::PI - 0.1, 0.2, 0.0);
        for _ in 0..1500 {
            let tm = u.torque(x[0], x[1]).clamp(-10.0, 10.0);
            x = dy.step(&x, &Control::new(0.0, tm));
        }
        assert!(
            (x[0] - std::f64::consts::PI).abs() < 1e-3 && x[1].abs() < 1e-3,
            "{x:?}"
        );
    }

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
        let e = UprightLqr::new(
            &ModelParams::default(),
            &UprightWeights {
                r_motor: 0.0,
                ..Default::default()
            },
        );
        assert!(matches!(e, Err(LqrError::BadWeight { key: "r_motor", .. })));
    }
}
