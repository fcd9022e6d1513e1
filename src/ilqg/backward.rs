//! The backward pass: the control law `du = k + K dx` and the quadratic cost-to-go along the
//! nominal trajectory (eqs. 14-20), with the control box handled by a box-QP at every step.

use super::boxqp;
use super::problem::Problem;
use super::settings::{BoundFeedback, Regularization, Settings};
use super::small::{mul, tr_mul};
use nalgebra::{SMatrix, SVector};

/// The backward pass failed at step `step`: the regularized Quu is not positive definite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotPositiveDefiniteAt {
    pub step: usize,
}

/// The expected cost change for step size a is `a * linear + a^2 * quadratic`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExpectedChange {
    pub linear: f64,
    pub quadratic: f64,
}

impl ExpectedChange {
    /// The expected cost change for step size `alpha` (negative = a reduction).
    #[inline]
    pub fn at(&self, alpha: f64) -> f64 {
        alpha * self.linear + alpha * alpha * self.quadratic
    }
}

/// Runs the backward pass along `(x, u)` with regularizer `lambda`, writing the feed-forward
/// steps into `kff` (also read as the box-QP warm start) and the gains into `gains`.
/// Returns the expected change and the mean relative feed-forward step (the gradient norm).
#[allow(clippy::too_many_arguments)]
pub fn backward_pass<P, const NX: usize, const NU: usize>(
    problem: &P,
    settings: &Settings,
    lambda: f64,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    kff: &mut [SVector<f64, NU>],
    gains: &mut [SMatrix<f64, NU, NX>],
) -> Result<(ExpectedChange, f64), NotPositiveDefiniteAt>
where
    P: Problem<NX, NU> + ?Sized,
{
    let n = u.len();
    let (mut vx, mut vxx) = problem.terminal_derivatives(&x[n]);
    let mut expected = ExpectedChange::default();
    let mut grad_sum = 0.0;
    let eye_u = SMatrix::<f64, NU, NU>::identity();

    for k in (0..n).rev() {
        let d = problem.derivatives(k, &x[k], &u[k]);
        let vxx_fx = mul(&vxx, &d.fx);
        let vxx_fu = mul(&vxx, &d.fu);
        let qx = d.lx + tr_mul(&d.fx, &vx);
        let qu = d.lu + tr_mul(&d.fu, &vx);
        let qxx = d.lxx + tr_mul(&d.fx, &vxx_fx);
        let quu = d.luu + tr_mul(&d.fu, &vxx_fu);
        let qux = d.lux + tr_mul(&d.fu, &vxx_fx);
        let (quu_reg, qux_reg) = match settings.regularization {
            Regularization::Control => (quu + eye_u * lambda, qux),
            Regularization::State => (
                quu + tr_mul(&d.fu, &d.fu) * lambda,
                qux + tr_mul(&d.fu, &d.fx) * lambda,
            ),
        };

        let b = problem.bounds(k, &x[k]);
        let lower = b.lower - u[k];
        let upper = b.upper - u[k];
        let qp = boxqp::solve(
            &quu_reg,
            &qu,
            &lower,
            &upper,
            &kff[k],
            settings.boxqp_max_iterations,
        )
        .map_err(|_| NotPositiveDefiniteAt { step: k })?;
        let kk = qp.x;

        // Feedback: free rows from the free-subspace Newton system, with the clamped
        // controls' own motion (their bound rows) carried through H_fc; clamped rows follow
        // their bound (or are zero, if so set).
        let mut clamped_rows = SMatrix::<f64, NU, NX>::zeros();
        for i in 0..NU {
            if let Some(at_upper) = qp.clamped[i] {
                if settings.bound_feedback == BoundFeedback::FollowBound {
                    let row = if at_upper {
                        b.d_upper.row(i)
                    } else {
                        b.d_lower.row(i)
                    };
                    clamped_rows.set_row(i, &row);
                }
            }
        }
        let mut rhs = qux_reg + mul(&quu_reg, &clamped_rows);
        for i in 0..NU {
            if qp.clamped[i].is_some() {
                rhs.set_row(i, &nalgebra::RowSVector::<f64, NX>::zeros());
            }
        }
        let mut gain = -mul(&qp.free_inverse, &rhs);
        for i in 0..NU {
            if qp.clamped[i].is_some() {
                gain.set_row(i, &clamped_rows.row(i));
            }
        }

        expected.linear += kk.dot(&qu);
        expected.quadratic += 0.5 * kk.dot(&(quu * kk));
        let mut rel = 0.0f64;
        for i in 0..NU {
            rel = rel.max(kk[i].abs() / (u[k][i].abs() + 1.0));
        }
        grad_sum += rel;

        // Vx  = Qx  + K' Quu k + K' Qu + Qux' k
        // Vxx = Qxx + K' Quu K + K' Qux + Qux' K   (symmetric by construction)
        vx = qx + tr_mul(&gain, &(mul(&quu, &kk) + qu)) + tr_mul(&qux, &kk);
        let cross = tr_mul(&gain, &qux);
        vxx = qxx + tr_mul(&gain, &mul(&quu, &gain)) + cross + cross.transpose();
        vxx = (vxx + vxx.transpose()) * 0.5;

        kff[k] = kk;
        gains[k] = gain;
    }
    Ok((expected, if n > 0 { grad_sum / n as f64 } else { 0.0 }))
}
