//! The safety layer's limits and timeouts (`safety:` in the plant bridge's parameters).

use crate::model::params::{check_non_negative, check_positive, check_range, ParamError};
use serde::{Deserialize, Serialize};

/// The test arm's range of motion [rad]: from past the swing-up's lowest swing (-0.72 rad)
/// to just over the upright. A knee's is narrower (it stops at about -0.1 rad).
pub const DEFAULT_RANGE: (f64, f64) = (-1.0, std::f64::consts::PI + 0.3);

/// Limits the bridge enforces whatever the controllers send. Every key is settable at run
/// time and takes effect on the next step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// The joint's range of motion, its lower end [rad]. Moving toward it the guard brakes in
    /// time to stop there (`brake_torque`); below it the PAM vents and the motor may only
    /// push the arm back up (torque >= 0); below it by `range_fault_margin` a fault latches.
    pub angle_min: f64,
    /// The range's upper end [rad], likewise: above it the PAM vents and the motor may only
    /// push the arm back down (torque <= 0).
    pub angle_max: f64,
    /// The motor torque the guard brakes with near an end of the range, and at most damps
    /// with once a range fault has latched [N m].
    pub brake_torque: f64,
    /// Past the range by this much [rad], a fault latches: the PAM vents and the motor damps
    /// the motion (never pushing further out) until `clear_fault`.
    pub range_fault_margin: f64,
    /// |theta_dot| above this [rad/s] is a latched fault.
    pub velocity_limit: f64,
    /// Pressure commands are clamped to [0, pressure_max] [MPa].
    pub pressure_max: f64,
    /// Motor torque commands are clamped to +-motor_torque_limit [N m].
    pub motor_torque_limit: f64,
    /// The most the applied pressure command may change per second [MPa/s]; 0: no limit.
    /// Venting (the safe command) is never rate limited.
    pub pressure_rate_limit: f64,
    /// The most the applied motor torque may change per second [N m/s]; 0: no limit. Going
    /// to zero (the safe command) is never rate limited.
    pub motor_rate_limit: f64,
    /// No valid sensor sample for this long [s] (on the caller's monotonic clock) is a
    /// latched fault.
    pub sensor_timeout: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            angle_min: DEFAULT_RANGE.0,
            angle_max: DEFAULT_RANGE.1,
            brake_torque: 30.0,
            range_fault_margin: 0.1,
            velocity_limit: 20.0,
            pressure_max: 0.6,
            motor_torque_limit: 300.0,
            pressure_rate_limit: 0.0,
            motor_rate_limit: 40_000.0,
            sensor_timeout: 0.05,
        }
    }
}

impl SafetyConfig {
    /// Checks every key; the error names it (`safety.<key>`) and its allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range(
            "safety.angle_min",
            self.angle_min,
            -10.0,
            10.0,
            "in [-10, 10] rad",
        )?;
        check_range(
            "safety.angle_max",
            self.angle_max,
            -10.0,
            10.0,
            "in [-10, 10] rad",
        )?;
        if self.angle_min >= self.angle_max {
            return Err(ParamError::Inconsistent {
                key: "safety.angle_min, safety.angle_max".into(),
                reason: format!(
                    "angle_min = {} must be below angle_max = {}",
                    self.angle_min, self.angle_max
                ),
            });
        }
        check_range(
            "safety.brake_torque",
            self.brake_torque,
            0.1,
            1000.0,
            "in [0.1, 1000] N m",
        )?;
        check_range(
            "safety.range_fault_margin",
            self.range_fault_margin,
            0.0,
            1.0,
            "in [0, 1] rad",
        )?;
        check_positive("safety.velocity_limit", self.velocity_limit)?;
        check_non_negative("safety.pressure_max", self.pressure_max)?;
        check_non_negative("safety.motor_torque_limit", self.motor_torque_limit)?;
        check_non_negative("safety.pressure_rate_limit", self.pressure_rate_limit)?;
        check_non_negative("safety.motor_rate_limit", self.motor_rate_limit)?;
        check_range(
            "safety.sensor_timeout",
            self.sensor_timeout,
            1e-4,
            60.0,
            "in [0.0001, 60] s",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        SafetyConfig::default().validate().unwrap();
        type Spoil = fn(&mut SafetyConfig);
        let cases: [(&str, Spoil); 5] = [
            ("safety.angle_min", |c| c.angle_min = f64::NAN),
            ("safety.angle_min, safety.angle_max", |c| c.angle_min = 5.0),
            ("safety.velocity_limit", |c| c.velocity_limit = 0.0),
            ("safety.motor_rate_limit", |c| c.motor_rate_limit = -1.0),
            ("safety.sensor_timeout", |c| c.sensor_timeout = 0.0),
        ];
        for (key, spoil) in cases {
            let mut c = SafetyConfig::default();
            spoil(&mut c);
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
    }
}
