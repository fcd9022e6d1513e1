//! Identification of the arm model from recorded runs (docs/model.md §10): the PAM map's
//! force scale, laxity, tendon stiffness and pressure offset from the load cell; the arm's
//! inertia, viscous friction and `m g l` (and Coulomb friction, reported) from the equation
//! of motion; the valve's time constant from the pressure response. Every fit is least
//! squares solved by the SVD ([`lsq`]), with a 95 % confidence interval per estimate.
//!
//! - [`Record`]: the signals of one run, one row per control period.
//! - [`identify`]: every estimate, and the model they make ([`Identified::model`]).
//! - [`validate()`]: the model simulated against a record it was not fitted on.
//! - [`excite`]: the identification experiment (motor multisine, PAM pressure steps and
//!   ramps) that gives the fits what they need.

pub mod arm_fit;
pub mod diagnose;
pub mod excite;
pub mod excite_plan;
pub mod filter;
pub mod lsq;
pub mod pam_fit;
pub mod validate;
pub mod valve_fit;

pub use validate::{validate, Validation};

use crate::model::{ModelParams, ParamError};
use serde::{Deserialize, Serialize};

/// Why an identification gave no model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// The record itself is unusable (lengths differ, a value is not finite, ...).
    #[error("the record is unusable: {0}")]
    BadRecord(String),
    /// Too few samples for a fit.
    #[error("{what}: {have} usable samples, at least {need} needed")]
    TooFewSamples {
        what: String,
        have: usize,
        need: usize,
    },
    /// The data do not tell these parameters apart: the run did not excite them.
    #[error(
        "{what}: the data do not determine {} (singular value ratio {singular_ratio:.1e}): \
         the run did not excite them; record an excitation run (`pe_request excite`)",
        parameters.join(", ")
    )]
    RankDeficient {
        what: String,
        parameters: Vec<String>,
        singular_ratio: f64,
    },
    /// An estimate that no arm can have.
    #[error("`{key}` = {value:.6} is not physical: {reason}")]
    NonPhysical {
        key: String,
        value: f64,
        reason: String,
    },
    /// The fitted equation explains too little of what was measured.
    #[error(
        "{what}: the fit explains only {:.1} % of the measured variation (at least {:.0} % \
         expected): {hint}{}",
        explained * 100.0,
        needed * 100.0,
        diagnosis.iter().map(|d| format!("\n  - {d}")).collect::<String>()
    )]
    PoorFit {
        what: String,
        explained: f64,
        needed: f64,
        hint: String,
        /// What disagrees with the motion, each a sentence (`diagnose`).
        diagnosis: Vec<String>,
    },
    /// An iterative fit that did not settle.
    #[error("{0}: the fit did not converge")]
    NoConvergence(String),
    /// The identified values do not make a valid model file.
    #[error("the identified model is invalid: {0}")]
    Model(#[from] ParamError),
}

/// The signals of one run at a fixed period, one row per control period `k`.
///
/// The commands are the ones applied over `[k, k+1]`, i.e. answering the measurement `k`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The period [s].
    pub dt: f64,
    /// Joint angle [rad] (encoder).
    pub theta: Vec<f64>,
    /// Measured PAM pressure [MPa].
    pub pressure: Vec<f64>,
    /// The pressure applied over the period [MPa] (after the regulator's range).
    pub pressure_command: Vec<f64>,
    /// Wire force from the load cell [N].
    pub force: Vec<f64>,
    /// The PAM torque delivered to the joint [N m].
    pub pam_torque: Vec<f64>,
    /// The motor torque applied over the period [N m].
    pub motor_torque: Vec<f64>,
    /// Where each run joined by [`Record::concat`] starts (empty: one run). The fits do
    /// not filter, differentiate or simulate across these joins.
    #[serde(default)]
    pub segments: Vec<usize>,
}

impl Record {
    /// The number of rows.
    pub fn len(&self) -> usize {
        self.theta.len()
    }

    /// Whether there is no row.
    pub fn is_empty(&self) -> bool {
        self.theta.is_empty()
    }

    /// Checks the period, that every column has one value per row, and that all are finite.
    pub fn check(&self) -> Result<(), IdentifyError> {
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt < 1.0) {
            return Err(IdentifyError::BadRecord(format!(
                "the period dt = {} s is not in (0, 1)",
                self.dt
            )));
        }
        let n = self.len();
        if self.segments.windows(2).any(|w| w[0] >= w[1]) {
            return Err(IdentifyError::BadRecord(format!(
                "`segments` = {:?} must be increasing",
                self.segments
            )));
        }
        for (name, col) in self.columns() {
            if col.len() != n {
                return Err(IdentifyError::BadRecord(format!(
                    "`{name}` has {} values, `theta` {n}",
                    col.len()
                )));
            }
            if let Some(k) = col.iter().position(|v| !v.is_finite()) {
                return Err(IdentifyError::BadRecord(format!(
                    "`{name}` is {} at row {k}",
                    col[k]
                )));
            }
        }
        Ok(())
    }

    fn columns(&self) -> [(&'static str, &Vec<f64>); 6] {
        [
            ("theta", &self.theta),
            ("pressure", &self.pressure),
            ("pressure_command", &self.pressure_command),
            ("force", &self.force),
            ("pam_torque", &self.pam_torque),
            ("motor_torque", &self.motor_torque),
        ]
    }

    /// The record of a run: row k is sample k's measurement with the command it answered
    /// (applied over `[k, k+1]`).
    pub fn from_samples(dt: f64, samples: &[excite::Sample]) -> Record {
        let mut r = Record {
            dt,
            ..Default::default()
        };
        for s in samples {
            r.theta.push(s.measured.theta);
            r.pressure.push(s.measured.pressure);
            r.pressure_command.push(s.command.pressure);
            r.force.push(s.measured.force);
            r.pam_torque.push(s.measured.pam_torque);
            r.motor_torque.push(s.command.motor_torque);
        }
        r
    }

    /// The runs of the record, as row ranges `[start, end)`.
    pub fn spans(&self) -> Vec<(usize, usize)> {
        let n = self.len();
        let mut starts: Vec<usize> = self.segments.iter().copied().filter(|&s| s < n).collect();
        if starts.first() != Some(&0) {
            starts.insert(0, 0);
        }
        starts.dedup();
        let mut out: Vec<(usize, usize)> = starts.windows(2).map(|w| (w[0], w[1])).collect();
        if let Some(&last) = starts.last() {
            if last < n {
                out.push((last, n));
            }
        }
        out
    }

    /// Rows `from..to` as a record of their own.
    pub fn slice(&self, from: usize, to: usize) -> Record {
        Record {
            segments: self
                .segments
                .iter()
                .filter(|&&s| s > from && s < to)
                .map(|s| s - from)
                .collect(),
            dt: self.dt,
            theta: self.theta[from..to].to_vec(),
            pressure: self.pressure[from..to].to_vec(),
            pressure_command: self.pressure_command[from..to].to_vec(),
            force: self.force[from..to].to_vec(),
            pam_torque: self.pam_torque[from..to].to_vec(),
            motor_torque: self.motor_torque[from..to].to_vec(),
        }
    }

    /// Several records of the same period, end to end; where each starts is kept in
    /// `segments`, so that the fits treat each run on its own.
    pub fn concat(records: &[Record]) -> Result<Record, IdentifyError> {
        let Some(first) = records.first() else {
            return Err(IdentifyError::BadRecord("no record".into()));
        };
        let mut out = Record {
            dt: first.dt,
            ..Default::default()
        };
        for r in records {
            let offset = out.len();
            out.segments.push(offset);
            out.segments
                .extend(r.segments.iter().filter(|&&s| s > 0).map(|s| s + offset));
            if (r.dt - first.dt).abs() > 1e-9 {
                return Err(IdentifyError::BadRecord(format!(
                    "records of different periods: {} s and {} s",
                    first.dt, r.dt
                )));
            }
            out.theta.extend(&r.theta);
            out.pressure.extend(&r.pressure);
            out.pressure_command.extend(&r.pressure_command);
            out.force.extend(&r.force);
            out.pam_torque.extend(&r.pam_torque);
            out.motor_torque.extend(&r.motor_torque);
        }
        Ok(out)
    }
}

/// One identified parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// The model file's dotted key (`arm.inertia`), or a derived name (`arm.mgl`).
    pub key: String,
    pub value: f64,
    /// Standard deviation.
    pub std: f64,
    /// The 95 % confidence interval.
    pub ci95: [f64; 2],
    pub unit: String,
    /// The value in the model the run was planned with.
    pub nominal: f64,
}

impl Estimate {
    fn new(key: &str, value: f64, std: f64, unit: &str, nominal: f64) -> Self {
        Self {
            key: key.into(),
            value,
            std,
            ci95: [value - lsq::Z95 * std, value + lsq::Z95 * std],
            unit: unit.into(),
            nominal,
        }
    }

    /// Whether the estimate differs from zero at the 95 % level.
    pub fn significant(&self) -> bool {
        self.ci95[0] > 0.0 || self.ci95[1] < 0.0
    }
}

/// Settings of the identification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentifySettings {
    /// The zero-phase low-pass applied before differentiating the angle [Hz].
    pub cutoff_hz: f64,
    /// The PAM fit uses rows with at least this wire force [N] (a slack wire says nothing).
    pub min_force: f64,
    /// The PAM fit leaves out rows whose torque from the load cell is within this much of
    /// eq. 11's limit [N m]: there the wire carries the limit, not eq. 2's force.
    pub limit_margin: f64,
    /// The longest latency of a command path tried (valve and motor), in periods.
    pub max_delay: usize,
}

impl Default for IdentifySettings {
    fn default() -> Self {
        Self {
            cutoff_hz: 10.0,
            min_force: 50.0,
            limit_margin: 1.0,
            max_delay: 3,
        }
    }
}

impl IdentifySettings {
    /// Checks the settings for records of period `dt`; the error names the setting.
    pub fn validate(&self, dt: f64) -> Result<(), IdentifyError> {
        let nyquist = 0.5 / dt;
        if !(self.cutoff_hz.is_finite() && self.cutoff_hz >= 0.5 && self.cutoff_hz < 0.8 * nyquist)
        {
            return Err(IdentifyError::BadRecord(format!(
                "`cutoff_hz` = {} must be in [0.5, {:.1}) Hz (0.8 of the Nyquist frequency at dt = {dt} s)",
                self.cutoff_hz,
                0.8 * nyquist
            )));
        }
        if !(self.min_force.is_finite() && self.min_force >= 0.0) {
            return Err(IdentifyError::BadRecord(format!(
                "`min_force` = {} must be finite and >= 0 N",
                self.min_force
            )));
        }
        if !(self.limit_margin.is_finite() && self.limit_margin >= 0.0) {
            return Err(IdentifyError::BadRecord(format!(
                "`limit_margin` = {} must be finite and >= 0 N m",
                self.limit_margin
            )));
        }
        if self.max_delay > 50 {
            return Err(IdentifyError::BadRecord(format!(
                "`max_delay` = {} must be at most 50 periods",
                self.max_delay
            )));
        }
        Ok(())
    }
}

/// What the identification found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identified {
    /// The model with every identified value in place (the rest as in the nominal model).
    pub model: ModelParams,
    /// Every estimate, in the order of the report.
    pub estimates: Vec<Estimate>,
    pub pam: pam_fit::PamFit,
    pub arm: arm_fit::ArmFit,
    pub valve: valve_fit::ValveFit,
}

/// Identifies the model from `record` (several runs can be joined with [`Record::concat`]),
/// starting from `nominal` (the model the runs were made with).
pub fn identify(
    record: &Record,
    nominal: &ModelParams,
    settings: &IdentifySettings,
) -> Result<Identified, IdentifyError> {
    record.check()?;
    settings.validate(record.dt)?;
    // The valve first: the PAM map is fitted against its response where it holds. Its
    // failure is reported after the map's and the arm's, which name what a run lacks.
    let valve = valve_fit::fit(record, nominal, settings);
    let pressure = pam_fit::Regressor::choose(record, settings, valve.as_ref().ok());
    let pam = pam_fit::fit(record, nominal, settings, &pressure)?;
    let arm = arm_fit::fit(record, nominal, settings)?;
    let valve = valve?;
    let mut model = *nominal;
    pam.apply(&mut model);
    arm.apply(&mut model);
    valve.apply(&mut model);
    model.validate()?;
    let mut estimates = pam.estimates.clone();
    estimates.extend(arm.estimates.iter().cloned());
    estimates.extend(valve.estimates.iter().cloned());
    Ok(Identified {
        model,
        estimates,
        pam,
        arm,
        valve,
    })
}

/// Fails with [`IdentifyError::NonPhysical`] unless `value > 0`.
fn require_positive(key: &str, value: f64, what: &str) -> Result<(), IdentifyError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(IdentifyError::NonPhysical {
            key: key.into(),
            value,
            reason: format!("{what} must be positive (a sensor's sign or scale may be wrong)"),
        })
    }
}
