//! The arm from its equation of motion (docs/model.md §6 and §9):
//!
//! ```text
//! tau_pam + tau_motor = I theta_ddot + mu theta_dot - g_sign m g l sin(theta) + c sgn(theta_dot)
//! ```
//!
//! linear in `(I, mu, m g l, c)`. The angle is low-passed forward and backward (no phase
//! lag) and differentiated by central differences; the torque and `sin(theta)` are
//! filtered by the same filter, so the equation holds between the filtered signals. The
//! motor torque is held over each period, and the second difference at `k` spans
//! `[k-1, k+1]`, so the torque that matches it is the mean of the commands of `k-1` and
//! `k`; the latency of the command path is found by trying delays of 0 to
//! `max_delay` periods and keeping the best fit. Coulomb friction is estimated and
//! reported; the suite's model has no such term, so `I`, `mu` and `m g l` are refitted
//! without it, and a significant one is named in the notes.

use super::filter::{derivative, second_derivative, zero_phase_lowpass};
use super::{lsq, require_positive, Estimate, IdentifyError, IdentifySettings, Record};
use crate::model::ModelParams;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The arm's estimates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmFit {
    pub inertia: f64,
    pub friction: f64,
    /// `m g l` [N m].
    pub mgl: f64,
    /// Coulomb friction [N m], from the fit with it (the model has no such term).
    pub coulomb: Estimate,
    /// The command path's latency found [periods].
    pub motor_delay: usize,
    pub samples: usize,
    /// Residual standard deviation [N m].
    pub residual_std: f64,
    /// The share of the torque's variance the fit explains (R^2).
    pub explained: f64,
    pub inflation: f64,
    pub notes: Vec<String>,
    pub estimates: Vec<Estimate>,
}

impl ArmFit {
    /// Puts the estimates into `model`: inertia and friction as they are, `m g l` as the
    /// mass (the length and gravity are kept).
    pub fn apply(&self, model: &mut ModelParams) {
        model.arm.inertia = self.inertia;
        model.arm.friction = self.friction;
        model.arm.mass = self.mgl / (model.arm.gravity * model.arm.length);
    }
}

/// The least share of the torque's variance the equation of motion must explain.
pub const MIN_EXPLAINED: f64 = 0.9;

/// Velocity scale of the smoothed sign [rad/s].
const SIGN_WIDTH: f64 = 0.05;

/// The filtered regression of one motor delay: columns `[theta_ddot, theta_dot, -g_sign
/// sin(theta), sgn(theta_dot)]`, right-hand side the torque. Each run of the record is
/// filtered on its own, and `edge` rows at both ends of each are left out.
pub(super) fn regression(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
    delay: usize,
    edge: usize,
) -> (Vec<[f64; 4]>, Vec<f64>) {
    let mut cols = vec![];
    let mut rhs = vec![];
    for (from, to) in record.spans() {
        let r = record.slice(from, to);
        let (c, b) = span_regression(&r, nominal, settings, delay, edge);
        cols.extend(c);
        rhs.extend(b);
    }
    (cols, rhs)
}

fn span_regression(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
    delay: usize,
    edge: usize,
) -> (Vec<[f64; 4]>, Vec<f64>) {
    let n = record.len();
    if n <= 2 * edge {
        return (vec![], vec![]);
    }
    let fs = 1.0 / record.dt;
    let lp = |x: &[f64]| zero_phase_lowpass(x, settings.cutoff_hz, fs);
    let th = lp(&record.theta);
    let v = derivative(&th, record.dt);
    let a = second_derivative(&th, record.dt);
    let gs = nominal.gravity_sign();
    let sin: Vec<f64> = record.theta.iter().map(|t| -gs * t.sin()).collect();
    let sin = lp(&sin);
    let sgn: Vec<f64> = v.iter().map(|w| (w / SIGN_WIDTH).tanh()).collect();
    let sgn = lp(&sgn);
    let motor = |k: usize| record.motor_torque[k.saturating_sub(delay)];
    let tau: Vec<f64> = (0..n)
        .map(|k| {
            let m = if k > 0 {
                0.5 * (motor(k - 1) + motor(k))
            } else {
                motor(k)
            };
            record.pam_torque[k] + m
        })
        .collect();
    let tau = lp(&tau);
    let rows = edge..n - edge;
    (
        rows.clone().map(|k| [a[k], v[k], sin[k], sgn[k]]).collect(),
        rows.map(|k| tau[k]).collect(),
    )
}

fn solve(
    cols: &[[f64; 4]],
    b: &[f64],
    with_coulomb: bool,
) -> Result<(lsq::LinearFit, f64), IdentifyError> {
    let names: &[&str] = if with_coulomb {
        &[
            "arm.inertia",
            "arm.friction",
            "arm.mgl",
            "arm.coulomb_friction",
        ]
    } else {
        &["arm.inertia", "arm.friction", "arm.mgl"]
    };
    let p = names.len();
    let a = DMatrix::from_fn(cols.len(), p, |i, j| cols[i][j]);
    let b = DVector::from_column_slice(b);
    let first = lsq::solve("arm", &a, &b, names, 1.0)?;
    let inflation = lsq::integrated_autocorrelation(first.residuals.as_slice());
    Ok((lsq::solve("arm", &a, &b, names, inflation)?, inflation))
}

/// Fits the arm; see the module documentation.
pub fn fit(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
) -> Result<ArmFit, IdentifyError> {
    let min_rows = 500;
    // (delay, regressors, torques, residual std) of the best delay so far.
    type Candidate = (usize, Vec<[f64; 4]>, Vec<f64>, f64);
    let mut best: Option<Candidate> = None;
    // The filters' ends are not settled: 3 / cutoff seconds are left out at both ends of
    // each run (the same rows for every delay tried, so that their fits compare).
    let edge = (3.0 / (settings.cutoff_hz * record.dt)).ceil() as usize + settings.max_delay + 2;
    for delay in 0..=settings.max_delay {
        let (cols, b) = regression(record, nominal, settings, delay, edge);
        if cols.len() < min_rows {
            return Err(IdentifyError::TooFewSamples {
                what: "arm (rows inside the filters' settled span)".into(),
                have: cols.len(),
                need: min_rows,
            });
        }
        let (f, _) = solve(&cols, &b, true)?;
        let rs = f.residual_std;
        if best.as_ref().is_none_or(|x| rs < x.3) {
            best = Some((delay, cols, b, rs));
        }
    }
    let (delay, cols, b, _) = best.expect("at least one delay tried");
    let (with_c, _) = solve(&cols, &b, true)?;
    let coulomb = Estimate::new(
        "arm.coulomb_friction",
        with_c.x[3],
        with_c.std(3),
        "N m",
        0.0,
    );
    let mut notes = vec![];
    if coulomb.significant() {
        notes.push(format!(
            "Coulomb friction {:.3} N m (95 % {:.3} .. {:.3}) is significant, but the model \
             has no such term: inertia, friction and m g l are fitted without it",
            coulomb.value, coulomb.ci95[0], coulomb.ci95[1]
        ));
    }
    let (f, inflation) = solve(&cols, &b, false)?;
    let (inertia, friction, mgl) = (f.x[0], f.x[1], f.x[2]);
    let mean = b.iter().sum::<f64>() / b.len() as f64;
    let total: f64 = b.iter().map(|v| (v - mean) * (v - mean)).sum();
    let explained = 1.0 - f.residuals.norm_squared() / total.max(1e-300);
    if explained < MIN_EXPLAINED {
        return Err(IdentifyError::PoorFit {
            what: "arm (equation of motion)".into(),
            explained,
            needed: MIN_EXPLAINED,
            hint: "check the signs and units of the motor torque, the load cell and the \
                   encoder, and that the commands are the ones the arm received"
                .into(),
            diagnosis: super::diagnose::arm_mismatch(record, nominal, settings),
        });
    }
    require_positive("arm.inertia", inertia, "the inertia")?;
    require_positive("arm.mgl", mgl, "m g l")?;
    if friction < -lsq::Z95 * f.std(1) {
        return Err(IdentifyError::NonPhysical {
            key: "arm.friction".into(),
            value: friction,
            reason: "viscous friction cannot be negative (check the velocity's sign and the \
                     command path's latency)"
                .into(),
        });
    }
    let friction = friction.max(0.0);
    let m = &nominal.arm;
    let estimates = vec![
        Estimate::new("arm.inertia", inertia, f.std(0), "kg m^2", m.inertia),
        Estimate::new("arm.friction", friction, f.std(1), "N m s/rad", m.friction),
        Estimate::new("arm.mgl", mgl, f.std(2), "N m", nominal.mgl()),
        Estimate::new(
            "arm.mass",
            mgl / (m.gravity * m.length),
            f.std(2) / (m.gravity * m.length),
            "kg",
            m.mass,
        ),
    ];
    Ok(ArmFit {
        inertia,
        friction,
        mgl,
        coulomb,
        motor_delay: delay,
        samples: cols.len(),
        residual_std: f.residual_std,
        explained,
        inflation,
        notes,
        estimates,
    })
}
