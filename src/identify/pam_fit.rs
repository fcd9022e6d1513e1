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
//! step solved by the SVD, with step halving. Each row is an output error: the model's
//! force, the implicit equation solved row by row, against the load cell's. No regressor
//! carries a sensor's noise, which would bias the estimates: the force inside `a*` is the
//! model's, and the pressure is the valve model's response to the commands where that
//! model explains the measurement ([`Regressor`]). Rows with a slack wire,
//! a contraction outside the fits' range, or a wire at eq. 11's torque limit carry no
//! information on the map and are left out (the contraction's selection is redone as the
//! estimate moves). The fit is made with and without each of the tendon spring and the
//! pressure offset, and the structure the data call for is kept (`select_structure`): a
//! spring or an offset whose interval contains zero (for the offset, also one under
//! [`MIN_OFFSET`]) is not.

use super::filter::zero_phase_lowpass;
use super::valve_fit::ValveFit;
use super::{lsq, require_positive, Estimate, IdentifyError, IdentifySettings, Record};
use crate::model::{ModelParams, TorqueLimits};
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

/// The pressure the map is fitted against, row by row, and where it came from.
#[derive(Debug, Clone)]
pub struct Regressor {
    pub values: Vec<f64>,
    /// For the valve model's response: its derivative in C, row by row, and C's variance.
    /// The map's estimates inherit C's error through it, and their covariance says so.
    pub sensitivity: Option<(Vec<f64>, f64)>,
    pub note: String,
}

impl Regressor {
    /// The pressure regressor. Its noise would bias the fit (errors in variables, made much
    /// worse by the four parameters' correlation where the pressure's span is narrow), so:
    /// when the valve model explains the measured pressure to its sensor noise (its
    /// response to the commands departs from the measurement by at most twice the
    /// departure's white part), that response, which carries no sensor noise; otherwise the
    /// measurement low-passed at `cutoff_hz`, forward and backward.
    pub fn choose(record: &Record, settings: &IdentifySettings, valve: Option<&ValveFit>) -> Self {
        let Some(valve) = valve else {
            return Self::filtered(
                record,
                settings,
                "the valve model could not be fitted".into(),
            );
        };
        let (simulated, d_dc) =
            super::valve_fit::simulated(record, valve.time_constant, valve.delay);
        let (rms, white) = super::valve_fit::mismatch(record, &simulated);
        if white > 0.0 && rms <= 2.0 * white {
            let c_std = valve.estimates.first().map_or(0.0, |e| e.std);
            return Self {
                values: simulated,
                sensitivity: Some((d_dc, c_std * c_std)),
                note: format!(
                    "pressure: the valve model's response to the commands (it departs from \
                     the measurement by {rms:.2e} MPa RMS, the sensor's noise)"
                ),
            };
        }
        Self::filtered(
            record,
            settings,
            format!(
                "the valve model departs from it by {rms:.2e} MPa RMS, more than its noise of \
                 {white:.2e}"
            ),
        )
    }

    /// The measurement low-passed; `why` the valve model's response is not used.
    fn filtered(record: &Record, settings: &IdentifySettings, why: String) -> Self {
        let mut values = Vec::with_capacity(record.len());
        for (from, to) in record.spans() {
            values.extend(zero_phase_lowpass(
                &record.pressure[from..to],
                settings.cutoff_hz,
                1.0 / record.dt,
            ));
        }
        Self {
            values,
            sensitivity: None,
            note: format!(
                "pressure: the measurement low-passed at {} Hz ({why})",
                settings.cutoff_hz
            ),
        }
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
    /// The residuals' integrated autocorrelation.
    inflation: f64,
}

/// Gauss-Newton iterations before the fit gives up.
const MAX_ITERATIONS: usize = 50;

/// Fixed-point steps for the model's force inside `a*`.
const FORCE_ITERATIONS: usize = 6;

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
    pressure: &Regressor,
) -> Result<PamFit, IdentifyError> {
    let mut notes = vec![pressure.note.clone()];
    let sol = select_structure(record, nominal, settings, pressure, &mut notes)?;
    let free = Free {
        compliance: sol.names.contains(&"pam.tendon_compliance"),
        offset: sol.names.contains(&"pam.pressure_offset"),
    };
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
    let inflation = sol.inflation;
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

/// Fits the map with and without each of the tendon compliance and the pressure offset,
/// and keeps the structure the data call for: among the fits whose free parameters are all
/// significant (a compliance above 0, an offset of at least [`MIN_OFFSET`], beyond their
/// 95 % intervals), the one with the lowest Bayesian information criterion. The two are
/// hard to tell apart where the pressure's span is narrow (inside eq. 11's limit), and
/// dropping first whichever is insignificant in the full fit can keep the wrong one. (The
/// rows are not corrupted by the residuals' autocorrelation here: a structure that misfits
/// leaves residuals more alike, and would gain by it.)
fn select_structure(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
    pressure: &Regressor,
    notes: &mut Vec<String>,
) -> Result<Solution, IdentifyError> {
    let mut best: Option<(f64, Solution)> = None;
    let mut first_error = None;
    for compliance in [true, false] {
        for offset in [true, false] {
            let free = Free { compliance, offset };
            let sol = match solve(record, nominal, settings, pressure, free) {
                Ok(sol) => sol,
                Err(e) => {
                    first_error.get_or_insert(e);
                    continue;
                }
            };
            if let Some(why) = insignificant(&sol) {
                notes.push(why);
                continue;
            }
            let n = sol.rows as f64;
            let k = sol.names.len() as f64;
            let bic = n * (sol.fit.residual_std.powi(2)).ln() + k * n.ln();
            if best.as_ref().is_none_or(|(b, _)| bic < *b) {
                best = Some((bic, sol));
            }
        }
    }
    let Some((_, sol)) = best else {
        return Err(first_error.unwrap_or_else(|| {
            IdentifyError::NoConvergence("PAM map: no structure could be fitted".into())
        }));
    };
    for (name, what) in [
        (
            "pam.tendon_compliance",
            "no tendon spring: an inextensible wire",
        ),
        ("pam.pressure_offset", "no pressure offset"),
    ] {
        if !sol.names.contains(&name) {
            notes.push(format!("{what} (the data call for none)"));
        }
    }
    Ok(sol)
}

/// Why a fit's tendon compliance or pressure offset is not worth its parameter, if it is not.
fn insignificant(sol: &Solution) -> Option<String> {
    let idx = |name: &str| sol.names.iter().position(|n| *n == name);
    if let Some(i) = idx("pam.pressure_offset") {
        let (v, s) = (sol.q[3], sol.fit.std(i));
        if v.abs() < (lsq::Z95 * s).max(MIN_OFFSET) {
            return Some(format!(
                "pressure offset {v:.4} +- {:.4} MPa is not significant, or under \
                 {MIN_OFFSET} MPa",
                lsq::Z95 * s
            ));
        }
    }
    if let Some(i) = idx("pam.tendon_compliance") {
        let (v, s) = (sol.q[2], sol.fit.std(i));
        if v < lsq::Z95 * s {
            return Some(format!(
                "tendon compliance {v:.3e} +- {:.3e} per N is not significantly above 0",
                lsq::Z95 * s
            ));
        }
    }
    None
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
    regressor: &Regressor,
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
    let pressure = &regressor.values;
    let margin = 0.002;
    let (amin, amax) = (p.alpha_min + margin, p.alpha_max - margin);
    let limits = TorqueLimits::new(&nominal.limits);
    // Rows where the wire carries eq. 11's limit (or is slack past theta_max) say nothing
    // of eq. 2: the limit, not the map, set the force.
    let free_of_limit: Vec<bool> = record
        .force
        .iter()
        .zip(&record.theta)
        .map(|(&f, &theta)| {
            theta < nominal.limits.theta_max
                && p.pulley_radius * f < limits.tau_max(theta) - settings.limit_margin
        })
        .collect();
    // Residuals and Jacobian at q, over the rows whose contraction is in range.
    let build = |q: &[f64; 4]| {
        let [s, sigma, kappa, p0] = *q;
        let mut rows_j: Vec<f64> = vec![];
        let mut rows_r: Vec<f64> = vec![];
        // Each used row's index and dF/dP.
        let mut rows_p: Vec<(usize, f64)> = vec![];
        for (k, &f) in record.force.iter().enumerate() {
            if f < settings.min_force || !free_of_limit[k] {
                continue;
            }
            let a0 = (p.pulley_radius * record.theta[k] - sigma) / p.rest_length;
            let pr = pressure[k] - p0;
            // The model's own force F = s g(a0 + kappa F), by fixed-point iteration from the
            // measured one (kappa s dg/da is a few percent, so each step gains a digit and
            // more). With the load cell's reading inside a* instead, its noise would be in
            // a regressor, and bias the fit.
            let mut force = f;
            for _ in 0..FORCE_ITERATIONS {
                let (aa, bb, _, _) = map_terms(nominal, a0 + kappa * force);
                force = s * (aa * pr + bb);
            }
            let a = a0 + kappa * force;
            if !(amin..=amax).contains(&a) {
                continue;
            }
            let (aa, bb, da, db) = map_terms(nominal, a);
            let g = aa * pr + bb;
            let ga = da * pr + db;
            // dF/dq of the implicit F: the explicit derivative over 1 - s kappa dg/da.
            let d = 1.0 / (1.0 - s * kappa * ga);
            rows_r.push(f - s * g);
            rows_p.push((k, s * aa * d));
            rows_j.push(g * d);
            rows_j.push(-s * ga / p.rest_length * d);
            if free.compliance {
                rows_j.push(s * ga * s * g * d);
            }
            if free.offset {
                rows_j.push(-s * aa * d);
            }
        }
        let n = rows_r.len();
        (
            DMatrix::from_row_slice(n, names.len(), &rows_j),
            DVector::from_vec(rows_r),
            rows_p,
        )
    };
    let min_rows = 200;
    let mut converged = false;
    for _ in 0..MAX_ITERATIONS {
        let (j, r, _) = build(&q);
        if r.len() < min_rows {
            return Err(IdentifyError::TooFewSamples {
                what: format!(
                    "PAM map (rows with a wire force of {} N or more, {} N m or more under \
                     eq. 11's limit, and a contraction in the fits' range)",
                    settings.min_force, settings.limit_margin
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
            let (_, rt, _) = build(&trial);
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
        let (_, r2, _) = build(&q);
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
    // The covariance at the solution, inflated by the residuals' correlation, plus what the
    // pressure regressor's error in C brings: a change dC moves the fit by v dC, with v the
    // least-squares answer to the rows' dF/dC.
    let (j, r, rows_p) = build(&q);
    let inflation = lsq::integrated_autocorrelation(r.as_slice());
    let mut fit = lsq::solve("PAM map", &j, &r, &names, inflation)?;
    if let Some((dp_dc, var_c)) = &regressor.sensitivity {
        let df_dc = DVector::from_iterator(rows_p.len(), rows_p.iter().map(|&(k, g)| g * dp_dc[k]));
        let v = lsq::solve("PAM map", &j, &df_dc, &names, 1.0)?.x;
        fit.covariance += &v * v.transpose() * *var_c;
    }
    // The residuals at q (the step from q is ~0 at convergence).
    fit.residuals = r.clone();
    fit.residual_std = (r.norm_squared() / (r.len() - names.len()) as f64).sqrt();
    Ok(Solution {
        q,
        fit,
        names,
        rows: r.len(),
        inflation,
    })
}
