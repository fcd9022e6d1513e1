//! The valve's time constant from the pressure response (docs/model.md §4 and §9): the
//! measured pressure against a first-order lag of the applied command,
//!
//! ```text
//! P_hat[k+1] = a P_hat[k] + (1 - a) P_cmd[k - d],   a = exp(-dt / C)
//! ```
//!
//! fitted as an output error (the simulated response against the measurement, so that
//! pressure noise does not bias C as it would in an equation error), by Gauss-Newton on C,
//! for each latency `d` up to `max_delay` periods; the best is kept. The response starts
//! once per run, from the run's first measured pressure (at row `d`), and its first
//! `SETTLE` periods are not scored:
//! restarting it from noisy measurements would bias C low (a shorter C makes each
//! restart's error die out sooner), and a stable first-order lag driven by the known
//! command does not drift.

use super::{lsq, require_positive, Estimate, IdentifyError, IdentifySettings, Record};
use crate::model::ModelParams;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The valve's estimates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValveFit {
    pub time_constant: f64,
    /// The command path's latency found [periods].
    pub delay: usize,
    pub samples: usize,
    /// Residual standard deviation [MPa].
    pub residual_std: f64,
    pub inflation: f64,
    pub estimates: Vec<Estimate>,
}

impl ValveFit {
    /// Puts the estimate into `model`.
    pub fn apply(&self, model: &mut ModelParams) {
        model.valve.time_constant = self.time_constant;
    }
}

/// Periods at the start of each run whose residuals are not scored (the start's error
/// dying out).
const SETTLE: usize = 500;

/// Gauss-Newton iterations before the fit gives up.
const MAX_ITERATIONS: usize = 40;

/// Residuals `P - P_hat` and their derivative with respect to C, each run of the record
/// simulated from its own first pressure (at row `delay`), its first `SETTLE` periods not
/// scored.
fn response(record: &Record, c: f64, delay: usize) -> (Vec<f64>, Vec<f64>) {
    let a = (-record.dt / c).exp();
    let da_dc = a * record.dt / (c * c);
    let mut r = Vec::with_capacity(record.len());
    let mut j = Vec::with_capacity(record.len());
    for (from, to) in record.spans() {
        if to <= from + delay {
            continue;
        }
        let (mut p, mut g) = (record.pressure[from + delay], 0.0);
        for k in from + delay..to {
            if k - from - delay >= SETTLE {
                r.push(record.pressure[k] - p);
                j.push(g);
            }
            let u = record.pressure_command[k - delay];
            // d/da of a p + (1 - a) u is p - u (with p's own derivative carried in g).
            g = a * g + (p - u) * da_dc;
            p = a * p + (1.0 - a) * u;
        }
    }
    (r, j)
}

/// The valve's response to the record's commands, row by row (the rows before `delay` in
/// each run keep their measurement), and its derivative with respect to C. Each run starts
/// from the initial pressure that fits its measurement best: the response is `a^j P_0`
/// plus the response from 0, so the least-squares `P_0` averages the sensor's noise over
/// the first time constants, where one measured sample would carry it through them.
pub fn simulated(record: &Record, c: f64, delay: usize) -> (Vec<f64>, Vec<f64>) {
    let a = (-record.dt / c).exp();
    let da_dc = a * record.dt / (c * c);
    let mut out = record.pressure.clone();
    let mut d_dc = vec![0.0; record.len()];
    for (from, to) in record.spans() {
        if to <= from + delay {
            continue;
        }
        // The response from 0, and the initial pressure's least-squares fit.
        let (mut zero, mut decay) = (0.0, 1.0);
        let (mut num, mut den) = (0.0, 0.0);
        let commands = &record.pressure_command[from..to - delay];
        let measured = &record.pressure[from + delay..to];
        for ((o, &p), &u) in out[from + delay..to].iter_mut().zip(measured).zip(commands) {
            *o = zero;
            num += decay * (p - zero);
            den += decay * decay;
            zero = a * zero + (1.0 - a) * u;
            decay *= a;
        }
        let p0 = num / den;
        let (mut decay, mut g) = (1.0, 0.0);
        for k in from + delay..to {
            out[k] += decay * p0;
            d_dc[k] = g;
            // d/dC of a p + (1 - a) u is (p - u) da/dC, with p's own derivative carried.
            g = a * g + (out[k] - record.pressure_command[k - delay]) * da_dc;
            decay *= a;
        }
    }
    (out, d_dc)
}

/// How the measured pressure departs from the valve model's response: the RMS of the
/// difference, and the RMS of its white part (from its first differences, which slow model
/// error hardly changes) [MPa]. Each run's first [`SETTLE`] periods are left out.
pub fn mismatch(record: &Record, simulated: &[f64]) -> (f64, f64) {
    let (mut sum, mut diff, mut n, mut nd) = (0.0, 0.0, 0usize, 0usize);
    for (from, to) in record.spans() {
        let mut last = None;
        let settled = (from + SETTLE).min(to)..to;
        for (p, s) in record.pressure[settled.clone()]
            .iter()
            .zip(&simulated[settled])
        {
            let e = p - s;
            sum += e * e;
            n += 1;
            if let Some(l) = last {
                diff += (e - l) * (e - l);
                nd += 1;
            }
            last = Some(e);
        }
    }
    (
        (sum / n.max(1) as f64).sqrt(),
        (diff / (2 * nd.max(1)) as f64).sqrt(),
    )
}

/// Fits C; see the module documentation.
pub fn fit(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
) -> Result<ValveFit, IdentifyError> {
    let need = 200;
    let (r0, _) = response(record, nominal.valve.time_constant, settings.max_delay);
    if r0.len() < need {
        return Err(IdentifyError::TooFewSamples {
            what: format!("valve (rows after the first {SETTLE} of each run)"),
            have: r0.len(),
            need,
        });
    }
    let mut best: Option<(f64, usize, f64)> = None;
    for delay in 0..=settings.max_delay {
        let mut c = nominal.valve.time_constant;
        let mut converged = false;
        for _ in 0..MAX_ITERATIONS {
            let (r, j) = response(record, c, delay);
            let jm = DMatrix::from_column_slice(j.len(), 1, &j);
            let step = lsq::solve(
                "valve",
                &jm,
                &DVector::from_vec(r.clone()),
                &["valve.time_constant"],
                1.0,
            )?;
            let ssr: f64 = r.iter().map(|v| v * v).sum();
            let mut t = 1.0;
            let mut next = None;
            for _ in 0..20 {
                let trial = c + t * step.x[0];
                if trial > 0.0 {
                    let (rt, _) = response(record, trial, delay);
                    if rt.iter().map(|v| v * v).sum::<f64>() <= ssr {
                        next = Some(trial);
                        break;
                    }
                }
                t *= 0.5;
            }
            // No step that lowers the residual: c is the minimum along the line.
            let Some(n) = next else {
                converged = true;
                break;
            };
            let done = (n - c).abs() < 1e-9 * c;
            c = n;
            if done {
                converged = true;
                break;
            }
        }
        if !converged {
            return Err(IdentifyError::NoConvergence(format!(
                "valve (latency {delay} periods: C = {c:.6} s after {MAX_ITERATIONS} iterations)"
            )));
        }
        let (r, _) = response(record, c, delay);
        let rms = (r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64).sqrt();
        if best.is_none_or(|b| rms < b.2) {
            best = Some((c, delay, rms));
        }
    }
    let (c, delay, _) = best.expect("at least one delay tried");
    require_positive("valve.time_constant", c, "the valve time constant")?;
    let (r, j) = response(record, c, delay);
    let jm = DMatrix::from_column_slice(j.len(), 1, &j);
    let rv = DVector::from_vec(r);
    let inflation = lsq::integrated_autocorrelation(rv.as_slice());
    let f = lsq::solve("valve", &jm, &rv, &["valve.time_constant"], inflation)?;
    let residual_std = (rv.norm_squared() / (rv.len() - 1) as f64).sqrt();
    let std = f.std(0);
    Ok(ValveFit {
        time_constant: c,
        delay,
        samples: rv.len(),
        residual_std,
        inflation,
        estimates: vec![Estimate::new(
            "valve.time_constant",
            c,
            std,
            "s",
            nominal.valve.time_constant,
        )],
    })
}
