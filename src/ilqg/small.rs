//! Fixed-size matrix products written as plain loops over const bounds, which the compiler
//! unrolls completely; for the 3x3 and 2x3 blocks of the backward pass they are markedly
//! faster than nalgebra's general `gemm` path.

use nalgebra::SMatrix;

/// `a * b`.
#[inline(always)]
pub fn mul<const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<f64, R, K>,
    b: &SMatrix<f64, K, C>,
) -> SMatrix<f64, R, C> {
    let mut out = [[0.0; R]; C];
    for (j, col) in out.iter_mut().enumerate() {
        for (i, v) in col.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in 0..K {
                s += a[(i, k)] * b[(k, j)];
            }
            *v = s;
        }
    }
    SMatrix::from_data(nalgebra::ArrayStorage(out))
}

/// `a' * b`.
#[inline(always)]
pub fn tr_mul<const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<f64, K, R>,
    b: &SMatrix<f64, K, C>,
) -> SMatrix<f64, R, C> {
    let mut out = [[0.0; R]; C];
    for (j, col) in out.iter_mut().enumerate() {
        for (i, v) in col.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in 0..K {
                s += a[(k, i)] * b[(k, j)];
            }
            *v = s;
        }
    }
    SMatrix::from_data(nalgebra::ArrayStorage(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2x3, Matrix3, Matrix3x2};

    #[test]
    fn products_match_nalgebra() {
        let a = Matrix3::from_fn(|i, j| (i * 3 + j) as f64 * 0.7 - 2.0);
        let b = Matrix3x2::from_fn(|i, j| (i as f64 - j as f64) * 1.3 + 0.1);
        let c = Matrix2x3::from_fn(|i, j| (i + 2 * j) as f64 - 1.5);
        assert!((mul(&a, &b) - a * b).norm() < 1e-12);
        assert!((mul(&c, &a) - c * a).norm() < 1e-12);
        assert!(
            (tr_mul(&b, &a.fixed_view::<3, 3>(0, 0).into_owned()) - b.transpose() * a).norm()
                < 1e-12
        );
        assert!((tr_mul(&a, &b) - a.transpose() * b).norm() < 1e-12);
    }
}
