//! The PAM map from the load cell (docs/model.md §3 and §9): force scale `s`, laxity
//! `sigma`, tendon compliance `1/k` and pressure offset `p0` in
//!
//! ```text
//! F = s ((f_u(a*) - f_l(a*)) (P - p0) + P_u f_l(a*) - P_l f_u(a*)) / (P_u - P_l)
//! a* = (r theta - sigma) / l_pam + F / k
//! ```
//!
//! with the fits `f_l`, `f_u` of the nominal model kept (they are the muscle type's data
//! sheet; `s` is how this muscle differs). Nonlinear least squares by Gauss-Newton, each
//! step solved by the SVD, with step halving. The measured force is used inside `a*`, so
//! each row is explicit. The measured pressure is low-passed (zero phase) first: its noise
//! would otherwise bias the estimates, as noise in a regressor does. Rows with a slack wire, or a contraction outside the fits' range,
//! carry no information on the map and are left out (the selection is redone as the
//! estimate moves). A pressure offset or a tendon spring that the data do not call for (its
//! interval contains zero; for the offset, also one under [`MIN_OFFSET`]) is dropped, and
//! the fit repeated without it.

use super::filter::zero_phase_lowpass;
use super::{lsq, require_positive, Estimate, IdentifyError, IdentifySettings, Record};
use crate::model::ModelParams;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The PAM map's estimates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PamFit {
    pub force_scale: f64,
    pub laxity: f64,
    /// `None`: the data call for no tendon spring (an inextensible wire).
    pub tendon_stiffness: Option<f64>,
    /// 0 when the data call for no offset.
    pub pressure_offset: f64,
    /// Rows used.
    pub samples: usize,
    /// Residual standard deviation [N].
    pub residual_std: f64,
    /// The residuals' integrated autocorrelation (covariance inflation).
    pub inflation: f64,
    /// What was dropped and why.
    pub notes: Vec<String>,
    pub estimates: Vec<Estimate>,
}

impl PamFit {
    /// Puts the estimates into `model`.
    pub fn apply(&self, model: &mut ModelParams) {
        model.pam.force_scale = self.force_scale;
        model.pam.laxity = self.laxity;
        model.pam.tendon_stiffness = self.tendon_stiffness;
        model.pam.pressure_offset = self.pressure_offset;
    }
}

/// Which of `[s, sigma, kappa = 1/k, p0]` are free.
#[derive(Debug, Clone, Copy)]
struct Free {
    compliance: bool,
    offset: bool,
}

struct Solution {
    q: [f64; 4],
    fit: lsq::LinearFit,
    names: Vec<&'static str>,
    rows: usize,
}

/// Gauss-Newton iterations before the fit gives up.
const MAX_ITERATIONS: usize = 50;

/// The smallest pressure offset worth a parameter [MPa]: a third of a percent of the
/// regulator's range, about the pressure sensor's noise. A smaller one that the fit calls
/// significant is more likely the other parameters' correlated error than an offset.
pub const MIN_OFFSET: f64 = 0.002;

const NAMES: [&str; 4] = [
    "pam.force_scale",
    "pam.laxity",
    "pam.tendon_compliance",
    "pam.pressure_offset",
];

/// Fits the map; see the module documentation.
pub fn fit(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
) -> Result<PamFit, IdentifyError> {
    let mut notes = vec![];
    let mut free = Free {
        compliance: true,
        offset: true,
    };
    let mut sol = solve(record, nominal, settings, free)?;
    loop {
        let idx = |name: &str| sol.names.iter().position(|n| *n == name);
        let mut changed = false;
        if let Some(i) = idx("pam.pressure_offset") {
            let (v, s) = (sol.q[3], sol.fit.std(i));
            if v.abs() < (lsq::Z95 * s).max(MIN_OFFSET) {
                notes.push(format!(
                    "pressure offset {v:.4} +- {:.4} MPa is not significant, or under \
                     {MIN_OFFSET} MPa: none fitted",
                    lsq::Z95 * s
                ));
                free.offset = false;
                changed = true;
            }
        }
        if let Some(i) = idx("pam.tendon_compliance") {
            let (v, s) = (sol.q[2], sol.fit.std(i));
            if v < lsq::Z95 * s {
                notes.push(format!(
                    "tendon compliance {v:.3e} +- {:.3e} per N is not significantly above 0: \
                     an inextensible wire",
                    lsq::Z95 * s
                ));
                free.compliance = false;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        sol = solve(record, nominal, settings, free)?;
    }
    let [s, sigma, kappa, p0] = sol.q;
    require_positive("pam.force_scale", s, "the force scale")?;
    let std_of = |name: &str| {
        sol.names
            .iter()
            .position(|n| *n == name)
            .map(|i| sol.fit.std(i))
    };
    let mut estimates = vec![
        Estimate::new(
            "pam.force_scale",
            s,
            std_of("pam.force_scale").unwrap_or(0.0),
            "-",
            nominal.pam.force_scale,
        ),
        Estimate::new(
            "pam.laxity",
            sigma,
            std_of("pam.laxity").unwrap_or(0.0),
            "m",
            nominal.pam.laxity,
        ),
    ];
    let tendon_stiffness = if free.compliance {
        let k = 1.0 / kappa;
        let sk = std_of("pam.tendon_compliance").unwrap_or(0.0) / (kappa * kappa);
        // The interval of k is the image of kappa's (k is monotone in kappa), not k +- sk.
        let sc = lsq::Z95 * std_of("pam.tendon_compliance").unwrap_or(0.0);
        let hi = if kappa - sc > 0.0 {
            1.0 / (kappa - sc)
        } else {
            f64::INFINITY
        };
        estimates.push(Estimate {
            key: "pam.tendon_stiffness".into(),
            value: k,
            std: sk,
            ci95: [1.0 / (kappa + sc), hi],
            unit: "N per unit contraction".into(),
            nominal: nominal.pam.tendon_stiffness.unwrap_or(f64::INFINITY),
        });
        Some(k)
    } else {
        None
    };
    if free.offset {
        estimates.push(Estimate::new(
            "pam.pressure_offset",
            p0,
            std_of("pam.pressure_offset").unwrap_or(0.0),
            "MPa",
            nominal.pam.pressure_offset,
        ));
    }
    let inflation = lsq::integrated_autocorrelation(sol.fit.residuals.as_slice());
    Ok(PamFit {
        force_scale: s,
        laxity: sigma,
        tendon_stiffness,
        pressure_offset: if free.offset { p0 } else { 0.0 },
        samples: sol.rows,
        residual_std: sol.fit.residual_std,
        inflation,
        notes,
        estimates,
    })
}

/// The nominal map's `A(a) = (f_u - f_l) / (P_u - P_l)`, `B(a)`, and their slopes.
fn map_terms(m: &ModelParams, a: f64) -> (f64, f64, f64, f64) {
    let p = &m.pam;
    let d = p.p_upper - p.p_lower;
    let (fl, fu) = (p.fit_lower.eval(a), p.fit_upper.eval(a));
    let (dl, du) = (p.fit_lower.slope(a), p.fit_upper.slope(a));
    (
        (fu - fl) / d,
        (p.p_upper * fl - p.p_lower * fu) / d,
        (du - dl) / d,
        (p.p_upper * dl - p.p_lower * du) / d,
    )
}

/// Gauss-Newton for the free parameters, from the nominal model.
fn solve(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
    free: Free,
) -> Result<Solution, IdentifyError> {
    let p = &nominal.pam;
    let mut q = [
        p.force_scale,
        p.laxity,
        p.tendon_stiffness.map_or(0.0, |k| 1.0 / k),
        p.pressure_offset,
    ];
    if !free.compliance {
        q[2] = 0.0;
    }
    if !free.offset {
        q[3] = 0.0;
    }
    let mut names = vec![NAMES[0], NAMES[1]];
    if free.compliance {
        names.push(NAMES[2]);
    }
    if free.offset {
        names.push(NAMES[3]);
    }
    // The pressure is a regressor: its noise would bias the fit (errors in variables, made
    // worse by the parameters' correlation). The true pressure is slow (the valve's lag),
    // so a zero-phase low-pass removes most of the noise and leaves the signal.
    let mut pressure = Vec::with_capacity(record.len());
    for (from, to) in record.spans() {
        pressure.extend(zero_phase_lowpass(
            &record.pressure[from..to],
            settings.cutoff_hz,
            1.0 / record.dt,
        ));
    }
    let margin = 0.002;
    let (amin, amax) = (p.alpha_min + margin, p.alpha_max - margin);
    // Residuals and Jacobian at q, over the rows whose contraction is in range.
    let build = |q: &[f64; 4]| {
        let [s, sigma, kappa, p0] = *q;
        let mut rows_j: Vec<f64> = vec![];
        let mut rows_r: Vec<f64> = vec![];
        for (k, &f) in record.force.iter().enumerate() {
            if f < settings.min_force {
                continue;
            }
            let a = (p.pulley_radius * record.theta[k] - sigma) / p.rest_length + kappa * f;
            if !(amin..=amax).contains(&a) {
                continue;
            }
            let (aa, bb, da, db) = map_terms(nominal, a);
            let pr = pressure[k] - p0;
            let g = aa * pr + bb;
            let ga = da * pr + db;
            rows_r.push(f - s * g);
            rows_j.push(g);
            rows_j.push(-s * ga / p.rest_length);
            if free.compliance {
                rows_j.push(s * ga * f);
            }
            if free.offset {
                rows_j.push(-s * aa);
            }
        }
        let n = rows_r.len();
        (
            DMatrix::from_row_slice(n, names.len(), &rows_j),
            DVector::from_vec(rows_r),
        )
    };
    let min_rows = 200;
    let mut converged = false;
    for _ in 0..MAX_ITERATIONS {
        let (j, r) = build(&q);
        if r.len() < min_rows {
            return Err(IdentifyError::TooFewSamples {
                what: format!(
                    "PAM map (rows with a wire force of {} N or more and a contraction in \
                     the fits' range)",
                    settings.min_force
                ),
                have: r.len(),
                need: min_rows,
            });
        }
        let ssr = r.norm_squared() / r.len() as f64;
        let step = lsq::solve("PAM map", &j, &r, &names, 1.0)?;
        // Step halving on the mean squared residual (the row set may change with q).
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..20 {
            let mut trial = q;
            let mut c = 0;
            for (i, free_i) in [true, true, free.compliance, free.offset]
                .into_iter()
                .enumerate()
            {
                if free_i {
                    trial[i] += t * step.x[c];
                    c += 1;
                }
            }
            let (_, rt) = build(&trial);
            if rt.len() >= min_rows && rt.norm_squared() / (rt.len() as f64) <= ssr {
                accepted = Some(trial);
                break;
            }
            t *= 0.5;
        }
        // No step that lowers the residual: q is the minimum along the Gauss-Newton line.
        let Some(next) = accepted else {
            converged = true;
            break;
        };
        let moved = (0..4).any(|i| (next[i] - q[i]).abs() > 1e-10 * (1.0 + q[i].abs()));
        q = next;
        let (_, r2) = build(&q);
        let new_ssr = r2.norm_squared() / r2.len().max(1) as f64;
        if !moved || ssr - new_ssr <= 1e-10 * ssr {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(IdentifyError::NoConvergence(format!(
            "PAM map (scale {:.5}, laxity {:.6} m, compliance {:.3e}, offset {:.5} MPa after \
             {MAX_ITERATIONS} iterations)",
            q[0], q[1], q[2], q[3]
        )));
    }
    // The covariance at the solution, inflated by the residuals' correlation.
    let (j, r) = build(&q);
    let inflation = lsq::integrated_autocorrelation(r.as_slice());
    let mut fit = lsq::solve("PAM map", &j, &r, &names, inflation)?;
    // The residuals at q (the step from q is ~0 at convergence).
    fit.residuals = r.clone();
    fit.residual_std = (r.norm_squared() / (r.len() - names.len()) as f64).sqrt();
    Ok(Solution {
        q,
        fit,
        names,
        rows: r.len(),
    })
}
