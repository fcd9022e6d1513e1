//! Validation of a model on a record it was not fitted on: the model, simulated from the
//! measured state through the recorded commands, against the measured angle, in windows
//! (a pendulum driven open loop drifts in phase over tens of seconds whatever the model;
//! what a controller needs is the next second right).

use super::filter::{derivative, zero_phase_lowpass};
use super::{IdentifyError, Record};
use crate::model::ModelParams;
use crate::plant::{Command, Plant, SimConfig, SimPlant};
use serde::{Deserialize, Serialize};

/// How a model predicted a record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// Window length [s].
    pub window: f64,
    pub windows: usize,
    /// RMS of the angle error over every window [rad].
    pub angle_rms: f64,
    /// The largest angle error [rad].
    pub angle_max: f64,
    /// RMS of the pressure error [MPa].
    pub pressure_rms: f64,
    /// RMS of the wire force error [N], over rows with a taut wire.
    pub force_rms: f64,
    /// The simulated angle, row by row (`NaN` outside the windows), for plots.
    pub simulated_theta: Vec<f64>,
}

/// Simulates `model` through `record` in windows of `window` seconds, each started from
/// the measured angle, the velocity of the filtered angle and the measured pressure.
pub fn validate(
    model: &ModelParams,
    record: &Record,
    window: f64,
) -> Result<Validation, IdentifyError> {
    record.check()?;
    let n = record.len();
    let w = (window / record.dt).round() as usize;
    if w < 2 || n < 2 * w {
        return Err(IdentifyError::TooFewSamples {
            what: format!("validation in windows of {window} s"),
            have: n,
            need: 2 * w.max(2),
        });
    }
    let th = zero_phase_lowpass(&record.theta, 10.0, 1.0 / record.dt);
    let v = derivative(&th, record.dt);
    let config = SimConfig {
        motor_limit: 1e6,
        ..Default::default()
    };
    let mut sim_theta = vec![f64::NAN; n];
    let (mut se, mut emax, mut count) = (0.0, 0.0f64, 0usize);
    let (mut sp, mut sf, mut nf) = (0.0, 0.0, 0usize);
    let mut windows = 0;
    let mut start = w / 2;
    let map = crate::model::PamMap::new(&model.pam);
    while start + w < n {
        let mut plant = SimPlant::new(model, &config);
        plant.set_state(th[start], v[start], record.pressure[start]);
        #[allow(clippy::needless_range_loop)] // k indexes six columns of the record
        for k in start..start + w {
            let m = plant
                .read()
                .map_err(|e| IdentifyError::BadRecord(e.to_string()))?;
            let e = m.theta - record.theta[k];
            se += e * e;
            emax = emax.max(e.abs());
            count += 1;
            sp += (m.pressure - record.pressure[k]).powi(2);
            if record.force[k] > 50.0 {
                let f = map.force_at(record.pressure[k], record.theta[k]).value;
                sf += (f - record.force[k]).powi(2);
                nf += 1;
            }
            sim_theta[k] = m.theta;
            plant
                .write(&Command {
                    pressure: record.pressure_command[k],
                    motor_torque: record.motor_torque[k],
                })
                .map_err(|e| IdentifyError::BadRecord(e.to_string()))?;
            plant
                .advance(record.dt)
                .map_err(|e| IdentifyError::BadRecord(e.to_string()))?;
        }
        windows += 1;
        start += w;
    }
    Ok(Validation {
        window,
        windows,
        angle_rms: (se / count.max(1) as f64).sqrt(),
        angle_max: emax,
        pressure_rms: (sp / count.max(1) as f64).sqrt(),
        force_rms: (sf / nf.max(1) as f64).sqrt(),
        simulated_theta: sim_theta,
    })
}
