//! Projected-Newton box-constrained QP (Tassa et al. 2014, Algorithm 3):
//! minimise `0.5 x' H x + g' x` subject to `lower <= x <= upper`.
//!
//! The inverse of the free-subspace Hessian is kept as a full-size matrix with zero rows and
//! columns for the clamped coordinates, so every size is fixed and nothing is allocated; for
//! one and two controls it is computed in closed form.

use nalgebra::{SMatrix, SVector};

/// The solution of a box-QP.
#[derive(Debug, Clone, Copy)]
pub struct BoxQpSolution<const N: usize> {
    /// The minimiser.
    pub x: SVector<f64, N>,
    /// Which coordinates are held at a bound (`Some(false)` lower, `Some(true)` upper).
    pub clamped: [Option<bool>; N],
    /// The inverse of the free-subspace Hessian, zero on clamped rows and columns.
    pub free_inverse: SMatrix<f64, N, N>,
}

/// The free-subspace Hessian is not positive definite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("box-QP Hessian is not positive definite on the free subspace")]
pub struct NotPositiveDefinite;

/// The inverse of `H_ff` embedded in an N x N matrix (zero where clamped).
#[inline(always)]
pub fn free_inverse<const N: usize>(
    h: &SMatrix<f64, N, N>,
    clamped: &[Option<bool>; N],
) -> Result<SMatrix<f64, N, N>, NotPositiveDefinite> {
    let free = |i: usize| clamped[i].is_none();
    let mut inv = SMatrix::<f64, N, N>::zeros();
    if N <= 2 {
        match (N, free(0), N == 2 && free(1)) {
            (2, true, true) => {
                let (a, b, d) = (h[(0, 0)], 0.5 * (h[(0, 1)] + h[(1, 0)]), h[(1, 1)]);
                let det = a * d - b * b;
                if !(a > 0.0 && det > 0.0 && det.is_finite()) {
                    return Err(NotPositiveDefinite);
                }
                let r = 1.0 / det;
                inv[(0, 0)] = d * r;
                inv[(0, 1)] = -b * r;
                inv[(1, 0)] = -b * r;
                inv[(1, 1)] = a * r;
            }
            (_, f0, f1) => {
                for (i, is_free) in [f0, f1].into_iter().enumerate().take(N) {
                    if is_free {
                        let a = h[(i, i)];
                        if !(a > 0.0 && a.is_finite()) {
                            return Err(NotPositiveDefinite);
                        }
                        inv[(i, i)] = 1.0 / a;
                    }
                }
            }
        }
        return Ok(inv);
    }
    let embedded = SMatrix::<f64, N, N>::from_fn(|i, j| {
        if free(i) && free(j) {
            h[(i, j)]
        } else if i == j {
            1.0
        } else {
            0.0
        }
    });
    let chol = embedded.cholesky().ok_or(NotPositiveDefinite)?;
    inv = chol.inverse();
    for i in 0..N {
        if !free(i) {
            inv.set_row(i, &nalgebra::RowSVector::<f64, N>::zeros());
            inv.set_column(i, &SVector::<f64, N>::zeros());
        }
    }
    Ok(inv)
}

/// Marks the coordinates held at a bound: at the lower bound with the gradient pushing down,
/// or at the upper bound with it pushing up.
#[inline(always)]
fn clamp_pattern<const N: usize>(
    x: &SVector<f64, N>,
    grad: &SVector<f64, N>,
    lower: &SVector<f64, N>,
    upper: &SVector<f64, N>,
) -> [Option<bool>; N] {
    let mut c = [None; N];
    for i in 0..N {
        if x[i] <= lower[i] && grad[i] > 0.0 {
            c[i] = Some(false);
        } else if x[i] >= upper[i] && grad[i] < 0.0 {
            c[i] = Some(true);
        }
    }
    c
}

/// The exact solution for two variables: the interior minimiser if it is feasible, else the
/// best of the four edge minimisers (a convex quadratic attains its box minimum on the
/// boundary when the interior one is outside).
#[inline(always)]
fn solve_2d<const N: usize>(
    h: &SMatrix<f64, N, N>,
    g: &SVector<f64, N>,
    lower: &SVector<f64, N>,
    upper: &SVector<f64, N>,
) -> Result<BoxQpSolution<N>, NotPositiveDefinite> {
    debug_assert_eq!(N, 2);
    let none = [None; N];
    let inv = free_inverse(h, &none)?;
    let interior = -(inv * g);
    let x = if (0..2).all(|i| interior[i] >= lower[i] && interior[i] <= upper[i]) {
        interior
    } else {
        let value = |x: &SVector<f64, N>| x.dot(g) + 0.5 * x.dot(&(h * x));
        let mut best = SVector::<f64, N>::zeros();
        let mut best_value = f64::INFINITY;
        // H is positive definite here, so its diagonal is positive.
        let reciprocal = [1.0 / h[(0, 0)], 1.0 / h[(1, 1)]];
        for fixed in 0..2 {
            let free = 1 - fixed;
            for bound in [lower[fixed], upper[fixed]] {
                let mut x = SVector::<f64, N>::zeros();
                x[fixed] = bound;
                x[free] = (-(g[free] + h[(free, fixed)] * bound) * reciprocal[free])
                    .clamp(lower[free], upper[free]);
                let v = value(&x);
                if v < best_value {
                    best_value = v;
                    best = x;
                }
            }
        }
        best
    };
    let clamped = clamp_pattern(&x, &(g + h * x), lower, upper);
    let free_inverse = if clamped == none {
        inv
    } else {
        free_inverse(h, &clamped)?
    };
    Ok(BoxQpSolution {
        x,
        clamped,
        free_inverse,
    })
}

/// Solves the box-QP: exactly for two variables, otherwise by projected Newton from the warm
/// start `x0` (clamped into the box first).
#[inline(always)]
pub fn solve<const N: usize>(
    h: &SMatrix<f64, N, N>,
    g: &SVector<f64, N>,
    lower: &SVector<f64, N>,
    upper: &SVector<f64, N>,
    x0: &SVector<f64, N>,
    max_iterations: usize,
) -> Result<BoxQpSolution<N>, NotPositiveDefinite> {
    const MIN_GRAD: f64 = 1e-8;
    const MIN_REL_IMPROVE: f64 = 1e-8;
    const ARMIJO: f64 = 0.1;
    const STEP_DEC: f64 = 0.6;
    const MIN_STEP: f64 = 1e-22;

    if N == 2 {
        return solve_2d(h, g, lower, upper);
    }
    // Fast path: the unconstrained minimiser is inside the box (the common case).
    let none = [None; N];
    let full = free_inverse(h, &none);
    if let Ok(inv) = &full {
        let x = -(inv * g);
        if (0..N).all(|i| x[i] >= lower[i] && x[i] <= upper[i]) {
            return Ok(BoxQpSolution {
                x,
                clamped: none,
                free_inverse: *inv,
            });
        }
    }

    let clamp =
        |x: SVector<f64, N>| SVector::<f64, N>::from_fn(|i, _| x[i].clamp(lower[i], upper[i]));
    let value = |x: &SVector<f64, N>| x.dot(g) + 0.5 * x.dot(&(h * x));

    let mut x = clamp(*x0);
    let mut val = value(&x);
    let mut clamped = none;
    let mut inv: Option<SMatrix<f64, N, N>> = None;
    let mut inv_pattern = none;

    for _ in 0..max_iterations {
        let grad = g + h * x;
        clamped = clamp_pattern(&x, &grad, lower, upper);
        if clamped.iter().all(|c| c.is_some()) {
            break;
        }
        if inv.is_none() || clamped != inv_pattern {
            inv = Some(if clamped == none {
                full?
            } else {
                free_inverse(h, &clamped)?
            });
            inv_pattern = clamped;
        }
        let hinv = inv.as_ref().expect("set above");
        let mut grad_free_norm = 0.0;
        for i in 0..N {
            if clamped[i].is_none() {
                grad_free_norm += grad[i] * grad[i];
            }
        }
        if grad_free_norm.sqrt() < MIN_GRAD {
            break;
        }
        // Newton step on the free subspace, clamped coordinates held where they are.
        let mut x_clamped_only = x;
        for i in 0..N {
            if clamped[i].is_none() {
                x_clamped_only[i] = 0.0;
            }
        }
        let newton = hinv * (g + h * x_clamped_only);
        let mut search = SVector::<f64, N>::zeros();
        for i in 0..N {
            if clamped[i].is_none() {
                search[i] = -newton[i] - x[i];
            }
        }
        let sdotg = search.dot(&grad);
        if sdotg >= 0.0 {
            break; // no descent direction: at the minimum to numerical precision
        }
        // Projected Armijo line search.
        let mut step = 1.0;
        let mut candidate = clamp(x + search * step);
        let mut cval = value(&candidate);
        while (cval - val) / (step * sdotg) < ARMIJO {
            step *= STEP_DEC;
            if step < MIN_STEP {
                break;
            }
            candidate = clamp(x + search * step);
            cval = value(&candidate);
        }
        if step < MIN_STEP {
            break;
        }
        let improve = val - cval;
        x = candidate;
        val = cval;
        if improve < MIN_REL_IMPROVE * val.abs() {
            break;
        }
    }
    // The inverse must describe the final clamp pattern.
    let free_inverse = match inv {
        Some(m) if inv_pattern == clamped => m,
        _ => free_inverse(h, &clamped)?,
    };
    Ok(BoxQpSolution {
        x,
        clamped,
        free_inverse,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};
    use proptest::prelude::*;

    /// Brute force over a fine grid refined around the best point.
    fn brute(h: &Matrix2<f64>, g: &Vector2<f64>, lo: &Vector2<f64>, hi: &Vector2<f64>) -> f64 {
        let v = |x: Vector2<f64>| x.dot(g) + 0.5 * x.dot(&(h * x));
        // The exact minimum is in the interior or on one of the four edges: check each.
        let mut best = f64::INFINITY;
        if let Some(inv) = h.try_inverse() {
            let x = -inv * g;
            if (0..2).all(|i| x[i] >= lo[i] && x[i] <= hi[i]) {
                best = v(x);
            }
        }
        for fixed in 0..2 {
            let free = 1 - fixed;
            for b in [lo[fixed], hi[fixed]] {
                // minimise over x_free with x_fixed = b
                let xf =
                    (-(g[free] + h[(free, fixed)] * b) / h[(free, free)]).clamp(lo[free], hi[free]);
                let mut x = Vector2::zeros();
                x[fixed] = b;
                x[free] = xf;
                best = best.min(v(x));
            }
        }
        best
    }

    proptest! {
        #[test]
        fn matches_exact_minimum_2d(a in 0.1f64..10.0, c in 0.1f64..10.0, r in -0.95f64..0.95,
                                     g0 in -20.0f64..20.0, g1 in -20.0f64..20.0,
                                     l0 in -3.0f64..0.0, l1 in -3.0f64..0.0, w0 in 0.0f64..4.0, w1 in 0.0f64..4.0) {
            let b = r * (a * c).sqrt();
            let h = Matrix2::new(a, b, b, c);
            let g = Vector2::new(g0, g1);
            let lo = Vector2::new(l0, l1);
            let hi = Vector2::new(l0 + w0, l1 + w1);
            let s = solve(&h, &g, &lo, &hi, &Vector2::zeros(), 100).unwrap();
            let v = s.x.dot(&g) + 0.5 * s.x.dot(&(h * s.x));
            prop_assert!((0..2).all(|i| s.x[i] >= lo[i] && s.x[i] <= hi[i]));
            let best = brute(&h, &g, &lo, &hi);
            prop_assert!(v <= best + 1e-7 * (1.0 + best.abs()), "{v} vs {best}");
        }
    }

    proptest! {
        /// The projected-Newton path (three variables) is checked against a fine grid search.
        #[test]
        fn projected_newton_3d_beats_grid(d0 in 0.5f64..5.0, d1 in 0.5f64..5.0, d2 in 0.5f64..5.0,
                                           o in -0.4f64..0.4, g in proptest::array::uniform3(-10.0f64..10.0)) {
            use nalgebra::{Matrix3, Vector3};
            let h = Matrix3::new(d0, o, 0.0, o, d1, o, 0.0, o, d2) + Matrix3::identity() * 0.5;
            let g = Vector3::from(g);
            let lo = Vector3::new(-1.0, -0.5, -2.0);
            let hi = Vector3::new(1.0, 0.5, 0.3);
            let s = solve(&h, &g, &lo, &hi, &Vector3::zeros(), 100).unwrap();
            let v = |x: &Vector3<f64>| x.dot(&g) + 0.5 * x.dot(&(h * x));
            let mut best = f64::INFINITY;
            let n = 40;
            for i in 0..=n { for j in 0..=n { for k in 0..=n {
                let x = Vector3::new(
                    lo[0] + (hi[0] - lo[0]) * i as f64 / n as f64,
                    lo[1] + (hi[1] - lo[1]) * j as f64 / n as f64,
                    lo[2] + (hi[2] - lo[2]) * k as f64 / n as f64);
                best = best.min(v(&x));
            }}}
            prop_assert!((0..3).all(|i| s.x[i] >= lo[i] && s.x[i] <= hi[i]));
            prop_assert!(v(&s.x) <= best + 1e-9, "{} > {}", v(&s.x), best);
        }
    }

    #[test]
    fn closed_form_inverse_matches_general_one() {
        use nalgebra::Matrix3;
        let h2 = Matrix2::new(4.0, 1.0, 1.0, 3.0);
        let inv = free_inverse(&h2, &[None, None]).unwrap();
        assert!((inv * h2 - Matrix2::identity()).norm() < 1e-14);
        let inv = free_inverse(&h2, &[None, Some(true)]).unwrap();
        assert_eq!(inv, Matrix2::new(0.25, 0.0, 0.0, 0.0));
        let h3 = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let inv = free_inverse(&h3, &[None, Some(false), None]).unwrap();
        let sub = Matrix2::new(4.0, 0.5, 0.5, 2.0).try_inverse().unwrap();
        assert!(
            (inv[(0, 0)] - sub[(0, 0)]).abs() < 1e-14 && (inv[(2, 0)] - sub[(1, 0)]).abs() < 1e-14
        );
        assert_eq!(inv.row(1).norm() + inv.column(1).norm(), 0.0);
    }

    #[test]
    fn indefinite_free_hessian_is_reported() {
        let h = Matrix2::new(-1.0, 0.0, 0.0, 1.0);
        let r = solve(
            &h,
            &Vector2::new(0.1, 0.1),
            &Vector2::new(-1.0, -1.0),
            &Vector2::new(1.0, 1.0),
            &Vector2::zeros(),
            50,
        );
        assert!(r.is_err());
    }
}
