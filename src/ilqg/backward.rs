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

    if n == 0 {
        return Ok((expected, 0.0));
    }
    let prepare = |k: usize| {
        (
            problem.linearize(k, &x[k], &u[k]),
            problem.control_box(k, &x[k]),
        )
    };
    let mut next = prepare(n - 1);
    for k in (0..n).rev() {
        let (lin, (lo, hi)) = next;
        if k > 0 {
            next = prepare(k - 1);
        }
        let q = problem.q_expansion(&lin, &vx, &vxx);
        let (qx, qu, qxx, quu, qux) = (q.qx, q.qu, q.qxx, q.quu, q.qux);
        let (quu_reg, qux_reg) = match settings.regularization {
            Regularization::Control => (quu + eye_u * lambda, qux),
            Regularization::State => (quu + q.fu_fu * lambda, qux + q.fu_fx * lambda),
        };

        let lower = lo - u[k];
        let upper = hi - u[k];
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
        let gain = if qp.clamped.iter().all(|c| c.is_none()) {
            -mul(&qp.free_inverse, &qux_reg)
        } else {
            clamped_gain(problem, settings, k, &x[k], &qp, &quu_reg, &qux_reg)
        };

        expected.linear += kk.dot(&qu);
        expected.quadratic += 0.5 * kk.dot(&(quu * kk));
        let mut rel = 0.0f64;
        for i in 0..NU {
            rel = rel.max(kk[i].abs() / (u[k][i].abs() + 1.0));
        }
        grad_sum += rel;

        // Vx  = Qx  + K' (Quu k + Qu) + Qux' k
        // Vxx = Qxx + K' (Quu K + Qux) + Qux' K, symmetric: the upper triangle, mirrored.
        vx = qx + tr_mul(&gain, &(mul(&quu, &kk) + qu)) + tr_mul(&qux, &kk);
        let m = mul(&quu, &gain) + qux;
        for i in 0..NX {
            for j in i..NX {
                let mut s = qxx[(i, j)];
                for r in 0..NU {
                    s += gain[(r, i)] * m[(r, j)] + qux[(r, i)] * gain[(r, j)];
                }
                vxx[(i, j)] = s;
                vxx[(j, i)] = s;
            }
        }

        kff[k] = kk;
        gains[k] = gain;
    }
    Ok((expected, grad_sum / n as f64))
}

/// The gain of a step where the box-QP clamped some controls: free rows from the
/// free-subspace Newton system with the clamped controls' own motion carried through H_fc;
/// clamped rows follow their bound (`BoundFeedback::FollowBound`) or are zero.
#[cold]
#[inline(never)]
fn clamped_gain<P, const NX: usize, const NU: usize>(
    problem: &P,
    settings: &Settings,
    k: usize,
    x: &SVector<f64, NX>,
    qp: &boxqp::BoxQpSolution<NU>,
    quu_reg: &SMatrix<f64, NU, NU>,
    qux_reg: &SMatrix<f64, NU, NX>,
) -> SMatrix<f64, NU, NX>
where
    P: Problem<NX, NU> + ?Sized,
{
    let b = problem.bounds(k, x);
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
    let mut rhs = qux_reg + mul(quu_reg, &clamped_rows);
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
    gain
}
