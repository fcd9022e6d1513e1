//! The motor stabilizer (Sec. IV, Fig. 4): the planned motor torque plus state feedback by
//! the iLQG gains along the plan; near the upright an LQR about theta = pi takes over the
//! feedback ("tau_m + tau_lqr") and, once a plan has ended there, holds the arm up. A plan
//! that holds its end is held where it ended: gravity's torque there (less the PAM's) and an
//! LQR about that angle.

use super::plan_following::PlanStep;
use crate::lqr::{wrap_angle, LqrError, UprightLqr, UprightWeights};
use crate::model::{ModelParams, State, TorqueLimits};
use serde::{Deserialize, Serialize};

/// Stabilizer settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorSettings {
    /// |tau_m| <= motor_limit [N m]. Default 300.
    pub motor_limit: f64,
    /// Whether the upright LQR may take over. Default true.
    pub lqr_enabled: bool,
    /// The LQR takes over within this angle of the upright [rad]. Default 0.3.
    pub lqr_capture_angle: f64,
    pub lqr: UprightWeights,
}

impl Default for MotorSettings {
    fn default() -> Self {
        Self {
            motor_limit: 300.0,
            lqr_enabled: true,
            lqr_capture_angle: 0.3,
            lqr: UprightWeights::default(),
        }
    }
}

/// What produced a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotorMode {
    /// No plan: zero torque.
    Safe,
    /// Planned torque + iLQG feedback.
    Plan,
    /// (Planned torque +) LQR about the upright.
    Lqr,
}

/// One command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorOutput {
    pub torque: f64,
    pub feedforward: f64,
    pub feedback: f64,
    pub mode: MotorMode,
    pub saturated: bool,
}

/// The stabilizer's state: whether it is holding the arm up after a plan.
#[derive(Debug, Clone)]
pub struct MotorController {
    settings: MotorSettings,
    model: ModelParams,
    lqr: UprightLqr,
    /// The LQR about the angle a plan holds at its end, by that angle (computed when the
    /// hold begins; `None` where none could be had, not tried again).
    hold: Option<(f64, Option<UprightLqr>)>,
    holding: bool,
}

impl MotorController {
    pub fn new(model: &ModelParams, settings: MotorSettings) -> Result<Self, LqrError> {
        Ok(Self {
            settings,
            model: *model,
            lqr: UprightLqr::new(model, &settings.lqr)?,
            hold: None,
            holding: false,
        })
    }

    /// The hold of a plan's last state (phase `Hold`): gravity's torque at the held angle,
    /// less the PAM torque measured (`x[2]`), as feed-forward, and an LQR about that angle
    /// as feedback. `(feed-forward, feedback)`; `None` if no LQR can be had there.
    fn hold_law(&mut self, x: &State, held: f64) -> Option<(f64, f64)> {
        if self.hold.is_none_or(|(angle, _)| angle != held) {
            let lqr = UprightLqr::about(&self.model, &self.settings.lqr, held).ok();
            self.hold = Some((held, lqr));
        }
        let lqr = self.hold?.1?;
        // At rest at `held`: 0 = tau_pam + tau_m + gravity_sign m g l sin(held). The PAM's
        // torque as the wire can carry it there (a fallback from the plan's valve state may
        // be more than that).
        let gravity = -self.model.gravity_sign() * self.model.mgl() * held.sin();
        let pam = TorqueLimits::new(&self.model.limits)
            .saturate(x[2], x[0])
            .value;
        Some((gravity - pam, lqr.torque(x[0], x[1])))
    }

    /// New settings (limit, LQR weights and capture angle), from the next period on; the
    /// hold after a swing-up is kept. On an LQR error nothing changes.
    pub fn set_settings(
        &mut self,
        model: &ModelParams,
        settings: MotorSettings,
    ) -> Result<(), LqrError> {
        self.lqr = UprightLqr::new(model, &settings.lqr)?;
        self.settings = settings;
        self.model = *model;
        self.hold = None;
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &MotorSettings {
        &self.settings
    }

    /// Whether `x` is inside the LQR's capture region.
    pub fn near_upright(&self, theta: f64) -> bool {
        self.settings.lqr_enabled
            && wrap_angle(theta - self.lqr.angle).abs() < self.settings.lqr_capture_angle
    }

    fn output(&self, feedforward: f64, feedback: f64, mode: MotorMode) -> MotorOutput {
        self.output_within(feedforward, feedback, mode, None)
    }

    fn output_within(
        &self,
        feedforward: f64,
        feedback: f64,
        mode: MotorMode,
        step_limit: Option<f64>,
    ) -> MotorOutput {
        let raw = feedforward + feedback;
        let lim = step_limit.map_or(self.settings.motor_limit, |l| {
            l.min(self.settings.motor_limit)
        });
        let torque = if raw.is_finite() {
            raw.clamp(-lim, lim)
        } else {
            0.0
        };
        MotorOutput {
            torque,
            feedforward,
            feedback,
            mode,
            saturated: torque != raw,
        }
    }

    /// The safe command (zero torque); stops holding.
    pub fn safe(&mut self) -> MotorOutput {
        self.holding = false;
        self.output(0.0, 0.0, MotorMode::Safe)
    }

    /// A safe command while the inputs are missing, keeping the state: if they come back
    /// with the arm still near the top, the LQR resumes holding it.
    pub fn safe_while_blind(&self) -> MotorOutput {
        self.output(0.0, 0.0, MotorMode::Safe)
    }

    /// One control period at measured state `x` (theta, theta_dot, measured PAM torque), with
    /// the plan's current step, or `None` when no plan step holds now. A step's own motor
    /// limit (the lead-in's and the end's) bounds the torque as well.
    pub fn next(&mut self, x: &State, step: Option<&PlanStep>) -> MotorOutput {
        let near = self.near_upright(x[0]);
        let lqr = || self.lqr.torque(x[0], x[1]);
        match step {
            Some(s) if s.phase == crate::phases::Phase::Hold => {
                self.holding = false;
                match self.hold_law(x, s.state[0]) {
                    Some((ff, fb)) => self.output_within(ff, fb, MotorMode::Lqr, s.motor_limit),
                    None => {
                        let fb = (s.gain.row(1) * s.deviation(x))[0];
                        self.output_within(s.control[1], fb, MotorMode::Plan, s.motor_limit)
                    }
                }
            }
            Some(s) => {
                let ff = s.control[1];
                // The LQR about the upright takes over in a task (the swing-up's end), not in
                // a lead-in or a controlled end, which may be lowering the arm from there.
                if near && s.phase == crate::phases::Phase::Tracking {
                    self.holding = true;
                    self.output_within(ff, lqr(), MotorMode::Lqr, s.motor_limit)
                } else {
                    self.holding = false;
                    let fb = (s.gain.row(1) * s.deviation(x))[0];
                    self.output_within(ff, fb, MotorMode::Plan, s.motor_limit)
                }
            }
            None if self.holding && near => self.output(0.0, lqr(), MotorMode::Lqr),
            None => self.safe(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Control;
    use nalgebra::Matrix2x3;

    #[test]
    fn modes_and_limits() {
        let model = ModelParams::default();
        let settings = MotorSettings {
            motor_limit: 10.0,
            ..Default::default()
        };
        let mut c = MotorController::new(&model, settings).unwrap();
        let step = PlanStep {
            index: 0,
            dt: 0.004,
            state: State::new(0.5, 0.0, 0.0),
            control: Control::new(0.0, 2.0),
            gain: Matrix2x3::new(0.0, 0.0, 0.0, -100.0, -10.0, 0.0),
            phase: crate::phases::Phase::Tracking,
            motor_limit: None,
        };
        let out = c.next(&State::new(0.51, 0.0, 0.0), Some(&step));
        assert_eq!(out.mode, MotorMode::Plan);
        assert!((out.torque - (2.0 - 1.0)).abs() < 1e-12);
        let out = c.next(&State::new(1.5, 0.0, 0.0), Some(&step));
        assert!(out.saturated && out.torque == -10.0);
        // Near the top the LQR takes over, and keeps holding after the plan ends.
        let out = c.next(&State::new(3.1, 0.0, 0.0), Some(&step));
        assert_eq!(out.mode, MotorMode::Lqr);
        let out = c.next(&State::new(3.1, 0.0, 0.0), None);
        assert_eq!(out.mode, MotorMode::Lqr);
        assert!(out.torque > 0.0, "pushes back toward pi: {}", out.torque);
        // Leaving the capture region ends the hold.
        assert_eq!(
            c.next(&State::new(2.0, 0.0, 0.0), None).mode,
            MotorMode::Safe
        );
        assert_eq!(
            c.next(&State::new(3.1, 0.0, 0.0), None).mode,
            MotorMode::Safe
        );
        let out = c.next(&State::new(f64::NAN, 0.0, 0.0), Some(&step));
        assert_eq!(out.torque, 0.0);
        // A step's own limit (a lead-in's) is the tighter one.
        let gentle = PlanStep {
            motor_limit: Some(3.0),
            ..step
        };
        let out = c.next(&State::new(1.5, 0.0, 0.0), Some(&gentle));
        assert!(out.saturated && out.torque == -3.0, "{out:?}");
        let loose = PlanStep {
            motor_limit: Some(50.0),
            ..step
        };
        assert_eq!(
            c.next(&State::new(1.5, 0.0, 0.0), Some(&loose)).torque,
            -10.0
        );
    }
}
