//! Linear least squares by the SVD (never the normal equations), with the parameter
//! covariance and a rank check that names the parameters the data cannot tell apart.

use super::IdentifyError;
use nalgebra::{DMatrix, DVector};

/// The two-sided 95 % quantile of the normal distribution (the fits have thousands of
/// degrees of freedom, where Student's t is the same to three digits).
pub const Z95: f64 = 1.959_964;

/// The smallest ratio of the smallest to the largest singular value of the column-scaled
/// regressor that still counts as full rank.
pub const MIN_SINGULAR_RATIO: f64 = 1e-6;

/// A solved linear least-squares problem `A x ~ b`.
#[derive(Debug, Clone)]
pub struct LinearFit {
    /// The estimate.
    pub x: DVector<f64>,
    /// Its covariance, `s^2 (A^T A)^-1` computed from the SVD, times `variance_inflation`.
    pub covariance: DMatrix<f64>,
    /// The residuals `b - A x`.
    pub residuals: DVector<f64>,
    /// Residual standard deviation `s` (n - p degrees of freedom).
    pub residual_std: f64,
    /// Smallest over largest singular value of the column-scaled regressor.
    pub singular_ratio: f64,
}

impl LinearFit {
    /// The standard deviation of parameter `i`.
    pub fn std(&self, i: usize) -> f64 {
        self.covariance[(i, i)].max(0.0).sqrt()
    }
}

/// Solves `A x ~ b` in the least-squares sense by the SVD of `A` with its columns scaled to
/// unit norm. `names` are the columns' parameter names, for the error when the columns are
/// (nearly) dependent: then the parameters with the largest share in the weakest direction
/// are named. `variance_inflation` multiplies the covariance: 1 for independent residuals,
/// the number of samples per independent one for filtered data.
pub fn solve(
    what: &str,
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    names: &[&str],
    variance_inflation: f64,
) -> Result<LinearFit, IdentifyError> {
    let (n, p) = a.shape();
    assert_eq!(names.len(), p, "one name per column");
    assert_eq!(b.len(), n, "one right-hand side per row");
    if n <= p + 1 {
        return Err(IdentifyError::TooFewSamples {
            what: what.to_string(),
            have: n,
            need: p + 2,
        });
    }
    let scale = DVector::from_iterator(
        p,
        a.column_iter().map(|c| {
            let norm = c.norm();
            if norm > 0.0 {
                norm
            } else {
                1.0
            }
        }),
    );
    let mut scaled = a.clone();
    for (j, mut c) in scaled.column_iter_mut().enumerate() {
        c /= scale[j];
    }
    let svd = scaled.svd(true, true);
    let s = &svd.singular_values;
    let (mut smax, mut smin, mut imin) = (0.0f64, f64::INFINITY, 0);
    for (i, &v) in s.iter().enumerate() {
        smax = smax.max(v);
        if v < smin {
            smin = v;
            imin = i;
        }
    }
    let ratio = if smax > 0.0 { smin / smax } else { 0.0 };
    let v_t = svd.v_t.as_ref().expect("V computed");
    // (a NaN ratio counts as deficient)
    if ratio.is_nan() || ratio < MIN_SINGULAR_RATIO {
        // The weakest direction: the parameters that move together without changing the fit.
        let weak = v_t.row(imin);
        let mut share: Vec<(usize, f64)> = weak.iter().map(|w| w.abs()).enumerate().collect();
        share.sort_by(|x, y| y.1.total_cmp(&x.1));
        let involved: Vec<String> = share
            .iter()
            .filter(|(_, w)| *w > 0.3)
            .map(|(j, _)| names[*j].to_string())
            .collect();
        return Err(IdentifyError::RankDeficient {
            what: what.to_string(),
            parameters: involved,
            singular_ratio: ratio,
        });
    }
    let u = svd.u.as_ref().expect("U computed");
    // x_scaled = V S^-1 U^T b
    let utb = u.transpose() * b;
    let mut y = DVector::zeros(p);
    for i in 0..p {
        y[i] = utb[i] / s[i];
    }
    let x_scaled = v_t.transpose() * y;
    let x = x_scaled.component_div(&scale);
    let residuals = b - a * &x;
    let dof = (n - p) as f64;
    let residual_std = (residuals.norm_squared() / dof).sqrt();
    // cov(x_scaled) = s^2 V S^-2 V^T; cov(x) = D^-1 cov(x_scaled) D^-1.
    let mut vs = v_t.transpose();
    for (i, mut c) in vs.column_iter_mut().enumerate() {
        c /= s[i];
    }
    let mut covariance =
        (&vs * vs.transpose()) * (residual_std * residual_std * variance_inflation);
    for i in 0..p {
        for j in 0..p {
            covariance[(i, j)] /= scale[i] * scale[j];
        }
    }
    Ok(LinearFit {
        x,
        covariance,
        residuals,
        residual_std,
        singular_ratio: ratio,
    })
}

/// How many samples one independent sample is worth in a residual series: the integrated
/// autocorrelation time `1 + 2 sum rho_k`, summed while the autocorrelation stays positive
/// (at least 1, at most a tenth of the series). Filtered signals and unmodelled slow
/// effects make neighbouring residuals alike; the covariance is inflated by this much.
pub fn integrated_autocorrelation(r: &[f64]) -> f64 {
    let n = r.len();
    if n < 20 {
        return 1.0;
    }
    let mean = r.iter().sum::<f64>() / n as f64;
    let c0: f64 = r.iter().map(|v| (v - mean) * (v - mean)).sum();
    if c0 <= 0.0 {
        return 1.0;
    }
    let mut tau = 1.0;
    for lag in 1..n / 10 {
        let c: f64 = (0..n - lag)
            .map(|i| (r[i] - mean) * (r[i + lag] - mean))
            .sum();
        let rho = c / c0;
        if rho <= 0.0 {
            break;
        }
        tau += 2.0 * rho;
    }
    tau.max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_line_and_its_standard_errors() {
        // y = 2 + 3 x with deterministic "noise" of known spread.
        let n = 2000;
        let xs: Vec<f64> = (0..n).map(|i| i as f64 / n as f64).collect();
        let noise: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { 0.1 } else { -0.1 })
            .collect();
        let a = DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { xs[i] });
        let b = DVector::from_fn(n, |i, _| 2.0 + 3.0 * xs[i] + noise[i]);
        let f = solve("line", &a, &b, &["c", "m"], 1.0).unwrap();
        assert!(
            (f.x[0] - 2.0).abs() < 0.01 && (f.x[1] - 3.0).abs() < 0.02,
            "{}",
            f.x
        );
        assert!((f.residual_std - 0.1).abs() < 1e-3);
        // Textbook: se(m) = s / sqrt(sum (x - mean)^2) = 0.1 / sqrt(n / 12).
        let se_m = 0.1 / (n as f64 / 12.0).sqrt();
        assert!(
            (f.std(1) / se_m - 1.0).abs() < 0.01,
            "{} vs {se_m}",
            f.std(1)
        );
    }

    #[test]
    fn dependent_columns_are_named() {
        let n = 100;
        let a = DMatrix::from_fn(n, 3, |i, j| match j {
            0 => 1.0,
            1 => i as f64,
            _ => 2.0 * i as f64, // twice column 1
        });
        let b = DVector::from_fn(n, |i, _| i as f64);
        match solve("dep", &a, &b, &["c", "u", "v"], 1.0) {
            Err(IdentifyError::RankDeficient { parameters, .. }) => {
                assert!(parameters.contains(&"u".to_string()), "{parameters:?}");
                assert!(parameters.contains(&"v".to_string()), "{parameters:?}");
                assert!(!parameters.contains(&"c".to_string()), "{parameters:?}");
            }
            other => panic!("{other:?}"),
        }
    }
}
