//! The PAM pressure converter (Sec. IV, Fig. 4): the pressure that eq. (6) gives for the
//! PAM torque target at the measured angle, plus a PI loop on (planned - measured PAM
//! torque), clamped to the regulator range, with anti-windup.
//!
//! The feed-forward inverts the regulator's pressure lag: with `P_k = P(tau_p[k], theta)` and
//! `P_k+1 = P(tau_p[k+1], theta + dtheta)` (eq. 6 at the measured angle, and at the angle the
//! plan moves to), it commands `P_k + (P_k+1 - P_k) / beta`, so the lagged pressure, and with
//! it the torque, lands on the plan's next torque even while the contraction changes. At a
//! fixed angle this is the pressure for the valve's target `tau_p + u1`. The PI loop compares
//! the torque the plan's state `tau_p[k]` delivers at the measured angle, `sat(tau_p[k],
//! theta)` (eq. 11), with the load cell's: the wire cannot carry more than eq. 11 allows,
//! so a planned state above the limit is no error to integrate.

use crate::model::pam::{ClampFlags, Clamped};
use crate::model::{ModelParams, PamMap, TorqueLimits};
use serde::{Deserialize, Serialize};

/// PI gains of the torque loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PamPiGains {
    /// Proportional gain [MPa per N m]. Default 0.001.
    pub kp: f64,
    /// Integral gain [MPa per N m s]. Default 0.004.
    pub ki: f64,
    /// Largest magnitude of the integral term [MPa]. Default 0.05.
    pub integral_limit: f64,
}

impl Default for PamPiGains {
    fn default() -> Self {
        Self {
            kp: 0.001,
            ki: 0.004,
            integral_limit: 0.05,
        }
    }
}

/// One command of the converter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureOutput {
    /// The pressure command, inside the regulator range [MPa].
    pub pressure: f64,
    /// The eq. (6) part [MPa].
    pub feedforward: f64,
    /// The PI part [MPa].
    pub correction: f64,
    /// The sum was clamped to the regulator range.
    pub saturated: bool,
    /// What the force map clamped while computing the feed-forward.
    pub map_flags: ClampFlags,
}

/// What the plan asks of the PAM at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PamDemand {
    /// The planned torque now, `tau_p[k]` [N m].
    pub torque: f64,
    /// The planned torque one step later, `tau_p[k+1]` [N m].
    pub next_torque: f64,
    /// The planned angle change over the step, `theta[k+1] - theta[k]` [rad].
    pub angle_step: f64,
}

/// The converter's state: the PI integral.
#[derive(Debug, Clone)]
pub struct PamController {
    map: PamMap,
    limits: TorqueLimits,
    regulator: (f64, f64),
    gains: PamPiGains,
    time_constant: f64,
    integral: f64,
}

impl PamController {
    pub fn new(model: &ModelParams, gains: PamPiGains) -> Self {
        Self {
            map: PamMap::new(&model.pam),
            limits: TorqueLimits::new(&model.limits),
            regulator: (model.pam.regulator_min, model.pam.regulator_max),
            gains,
            time_constant: model.valve.time_constant,
            integral: 0.0,
        }
    }

    /// New PI gains, from the next period on; the integral is kept (clamped to the new
    /// `integral_limit`).
    pub fn set_gains(&mut self, gains: PamPiGains) {
        self.gains = gains;
        self.integral = self
            .integral
            .clamp(-gains.integral_limit, gains.integral_limit);
    }

    pub fn gains(&self) -> &PamPiGains {
        &self.gains
    }

    /// The PI integral [N m].
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Forgets the integral (a new plan, or after a safe period).
    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    /// The safe command: vented.
    pub fn safe(&mut self) -> PressureOutput {
        self.reset();
        PressureOutput {
            pressure: self.regulator.0,
            feedforward: 0.0,
            correction: 0.0,
            saturated: false,
            map_flags: ClampFlags::default(),
        }
    }

    /// One control period of `dt` seconds.
    pub fn next(
        &mut self,
        demand: &PamDemand,
        measured_angle: f64,
        measured_torque: f64,
        dt: f64,
    ) -> PressureOutput {
        let now = self.map.lag_pressure(demand.torque, measured_angle);
        let next = self
            .map
            .lag_pressure(demand.next_torque, measured_angle + demand.angle_step);
        let beta = 1.0 - (-dt / self.time_constant).exp();
        let ff = Clamped {
            value: now.value + (next.value - now.value) / beta,
            flags: next.flags,
        };
        let deliverable = self.limits.saturate(demand.torque, measured_angle).value;
        let error = deliverable - measured_torque;
        let (lo, hi) = self.regulator;
        let candidate = (self.integral + self.gains.ki * error * dt)
            .clamp(-self.gains.integral_limit, self.gains.integral_limit);
        let unclamped = ff.value + self.gains.kp * error + candidate;
        // Anti-windup: do not integrate further into a saturated output.
        let winding_up = (unclamped > hi && error > 0.0) || (unclamped < lo && error < 0.0);
        if !winding_up && error.is_finite() {
            self.integral = candidate;
        }
        let correction = self.gains.kp * error + self.integral;
        let raw = ff.value + correction;
        let pressure = if raw.is_finite() {
            raw.clamp(lo, hi)
        } else {
            lo
        };
        PressureOutput {
            pressure,
            feedforward: ff.value,
            correction,
            saturated: pressure != raw,
            map_flags: ff.flags,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Command, Plant, SimConfig, SimPlant};

    #[test]
    fn feedforward_alone_reaches_the_target_and_pi_removes_model_error() {
        let model = ModelParams::default();
        // The plant's PAM is 10% weaker than the converter's model believes.
        let mut weak = model;
        weak.pam.fit_lower.a *= 0.9;
        weak.pam.fit_lower.b *= 0.9;
        weak.pam.fit_lower.c *= 0.9;
        weak.pam.fit_upper.a *= 0.9;
        weak.pam.fit_upper.b *= 0.9;
        weak.pam.fit_upper.c *= 0.9;
        let run = |gains: PamPiGains| {
            let mut plant = SimPlant::new(&weak, &SimConfig::default());
            plant.lock_joint(Some(0.6));
            let mut c = PamController::new(&model, gains);
            let mut m = plant.read().unwrap();
            for _ in 0..2500 {
                let d = PamDemand {
                    torque: 30.0,
                    next_torque: 30.0,
                    angle_step: 0.0,
                };
                let out = c.next(&d, m.theta, m.pam_torque, model.dt);
                assert!(out.pressure >= 0.0 && out.pressure <= 0.6);
                plant
                    .write(&Command {
                        pressure: out.pressure,
                        motor_torque: 0.0,
                    })
                    .unwrap();
                plant.advance(model.dt).unwrap();
                m = plant.read().unwrap();
            }
            m.pam_torque
        };
        let ff_only = run(PamPiGains {
            kp: 0.0,
            ki: 0.0,
            integral_limit: 0.0,
        });
        let with_pi = run(PamPiGains::default());
        assert!(
            (ff_only - 30.0).abs() > 1.0,
            "the model error should show without PI: {ff_only}"
        );
        assert!(
            (with_pi - 30.0).abs() < 0.05,
            "PI should remove it: {with_pi}"
        );
    }

    /// The load cell cannot read more than eq. 11 lets the wire carry: a plan whose torque
    /// state is above the limit (the arm moved on while the valve held its pressure), or
    /// past theta_max where the wire is slack, leaves nothing for the integral.
    #[test]
    fn a_planned_torque_beyond_the_limit_is_not_integrated() {
        let model = ModelParams::default();
        let limits = TorqueLimits::new(&model.limits);
        let mut c = PamController::new(&model, PamPiGains::default());
        for (theta, planned) in [(1.2, 60.0), (1.7, 15.0)] {
            let delivered = limits.saturate(planned, theta).value;
            assert!(delivered < planned - 10.0);
            for _ in 0..1000 {
                let d = PamDemand {
                    torque: planned,
                    next_torque: planned,
                    angle_step: 0.0,
                };
                c.next(&d, theta, delivered, model.dt);
            }
            assert_eq!(c.integral(), 0.0, "at {theta} rad");
        }
    }

    #[test]
    fn anti_windup_stops_integrating_at_the_limit() {
        let model = ModelParams::default();
        let mut c = PamController::new(
            &model,
            PamPiGains {
                kp: 0.0,
                ki: 1.0,
                integral_limit: 10.0,
            },
        );
        // An unreachable torque: saturated high for a long time.
        for _ in 0..1000 {
            let out = c.next(
                &PamDemand {
                    torque: 500.0,
                    next_torque: 500.0,
                    angle_step: 0.0,
                },
                0.3,
                0.0,
                0.004,
            );
            assert_eq!(out.pressure, 0.6);
        }
        // As soon as the error reverses, the command leaves saturation at once.
        let out = c.next(
            &PamDemand {
                torque: 20.0,
                next_torque: 20.0,
                angle_step: 0.0,
            },
            0.3,
            40.0,
            0.004,
        );
        assert!(out.pressure < 0.6, "wound up: {}", out.pressure);
        let safe = c.safe();
        assert_eq!(safe.pressure, 0.0);
        let out = c.next(
            &PamDemand {
                torque: f64::NAN,
                next_torque: 1.0,
                angle_step: 0.0,
            },
            0.3,
            0.0,
            0.004,
        );
        assert!(out.pressure.is_finite());
    }
}
