//! What a receding-horizon execution is asked for.

use serde::{Deserialize, Serialize};

/// The MPC's knobs. The defaults are the ones the figures of docs/mpc.md use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcSettings {
    /// The horizon H [s]. Default 1.0 (N = 250 at 250 Hz).
    pub horizon: f64,
    /// iLQG iterations per cycle (fewer if the solver converges first). Default 2.
    pub iterations: usize,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            horizon: 1.0,
            iterations: 2,
        }
    }
}

/// A setting that cannot be run, naming it and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcSettingsError {
    #[error("mpc.horizon = {value} s: it must be finite and at least 2 samples ({min} s)")]
    Horizon { value: f64, min: f64 },
    #[error("mpc.iterations = {0}: it must be between 1 and 100")]
    Iterations(usize),
}

impl MpcSettings {
    /// Checks the settings for sampling time `dt`.
    pub fn validate(&self, dt: f64) -> Result<(), MpcSettingsError> {
        if !(self.horizon.is_finite() && self.horizon >= 2.0 * dt - 1e-12) {
            return Err(MpcSettingsError::Horizon {
                value: self.horizon,
                min: 2.0 * dt,
            });
        }
        if !(1..=100).contains(&self.iterations) {
            return Err(MpcSettingsError::Iterations(self.iterations));
        }
        Ok(())
    }

    /// The horizon in samples of `dt`.
    pub fn steps(&self, dt: f64) -> usize {
        ((self.horizon / dt).round() as usize).max(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        let s = MpcSettings::default();
        assert!(s.validate(0.004).is_ok());
        assert_eq!(s.steps(0.004), 250);
        let e = MpcSettings {
            horizon: 0.001,
            ..s
        }
        .validate(0.004)
        .unwrap_err();
        assert!(e.to_string().contains("mpc.horizon = 0.001"), "{e}");
        let e = MpcSettings {
            horizon: f64::NAN,
            ..s
        }
        .validate(0.004)
        .unwrap_err();
        assert!(e.to_string().contains("NaN"), "{e}");
        let e = MpcSettings { iterations: 0, ..s }
            .validate(0.004)
            .unwrap_err();
        assert!(e.to_string().contains("mpc.iterations = 0"), "{e}");
    }
}
