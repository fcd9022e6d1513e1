//! What a task may ask of this arm: checked before it is planned, and its plan checked once
//! solved, so that what the planner accepts it can execute, end held or at rest, and never
//! take the joint past its range. Every refusal names the field and the range it must lie
//! in.
//!
//! - **A swing**: its span `offset +- amplitude` inside the joint's range less a margin (for
//!   the safety layer's braking), at most [`MAX_SWING_FREQUENCY`], its peak speed within
//!   [`SPEED_SHARE`] of the safety layer's `velocity_limit`; ending held at the offset only
//!   where the hold can hold it.
//! - **A swing-up**: a target in the upper half (from pi/2) that the task's own motor can
//!   hold at rest, within [`HOLD_SHARE`] of its limit (above theta_max the PAM pulls
//!   nothing), inside the range less the margin; a duration in [`SWING_UP_DURATION`].
//! - **The excitation**: its set point's span inside the range less the margin.
//! - **Any plan**: every planned angle inside the range.

use crate::identify::excite::ExciteSettings;
use crate::model::{ModelParams, TorqueLimits};
use crate::phases::EndMode;
use crate::safety::SafetyConfig;
use crate::task::{TaskKind, TaskSpec};
use std::f64::consts::{FRAC_PI_2, PI};

/// The fastest swing [Hz] (the paper's tasks go to 4 Hz).
pub const MAX_SWING_FREQUENCY: f64 = 5.0;

/// A swing's peak speed is at most this share of the safety layer's `velocity_limit`.
pub const SPEED_SHARE: f64 = 0.8;

/// A hold may need at most this share of the motor's limit (the rest is for the feedback).
pub const HOLD_SHARE: f64 = 0.8;

/// A swing-up's duration [s]: shorter cannot pump the arm up, longer only pumps it longer.
pub const SWING_UP_DURATION: (f64, f64) = (2.0, 10.0);

/// Where the arm may be taken, and what holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// The joint's range [rad] (the safety layer's `angle_min`, `angle_max`).
    pub range: (f64, f64),
    /// Kept clear of each end of the range by tasks' references [rad].
    pub margin: f64,
    /// The safety layer's velocity limit [rad/s].
    pub velocity_limit: f64,
    /// The motor's limit in a hold, the gentle limit of executed plans [N m].
    pub hold_motor_limit: f64,
}

impl Envelope {
    /// The envelope of a safety configuration, with holds within `hold_motor_limit`.
    pub fn new(safety: &SafetyConfig, hold_motor_limit: f64) -> Self {
        Self {
            range: (safety.angle_min, safety.angle_max),
            margin: 0.1,
            velocity_limit: safety.velocity_limit,
            hold_motor_limit,
        }
    }

    /// The range less the margin: where references may go.
    pub fn inside(&self) -> (f64, f64) {
        (self.range.0 + self.margin, self.range.1 - self.margin)
    }

    fn where_allowed(&self) -> String {
        let (lo, hi) = self.inside();
        format!(
            "[{lo:.3}, {hi:.3}] rad (the joint's range, the plant bridge's safety.angle_min .. \
             angle_max, less {:.1} rad at each end)",
            self.margin
        )
    }

    /// Whether the arm can be held at rest at `angle` with the motor within `motor_limit`
    /// (times [`HOLD_SHARE`]) and the PAM's pull there (0 from theta_max on).
    pub fn holdable(&self, model: &ModelParams, angle: f64, motor_limit: f64) -> bool {
        let gravity = -model.gravity_sign() * model.mgl() * angle.sin();
        let pam = TorqueLimits::new(&model.limits)
            .saturate(f64::INFINITY, angle)
            .value;
        let budget = HOLD_SHARE * motor_limit;
        // gravity = tau_pam + tau_m, tau_pam in [0, pam], |tau_m| <= budget.
        gravity >= -budget && gravity <= pam + budget
    }

    /// The task `spec` (a request's, before it is planned), for `model`.
    pub fn check(&self, spec: &TaskSpec, model: &ModelParams) -> Result<(), String> {
        let (lo, hi) = self.inside();
        match spec.kind {
            TaskKind::Swing {
                frequency,
                amplitude,
                offset,
            } => {
                if frequency > MAX_SWING_FREQUENCY {
                    return Err(format!(
                        "`frequency` = {frequency} Hz is over the {MAX_SWING_FREQUENCY} Hz a swing \
                         of this arm may have"
                    ));
                }
                let (a, b) = (offset - amplitude, offset + amplitude);
                if a < lo || b > hi {
                    return Err(format!(
                        "`offset` +- `amplitude` = [{a:.3}, {b:.3}] rad leaves {}",
                        self.where_allowed()
                    ));
                }
                let speed = amplitude * 2.0 * PI * frequency;
                if speed > SPEED_SHARE * self.velocity_limit {
                    return Err(format!(
                        "the swing's peak speed `amplitude` x 2 pi `frequency` = {speed:.2} rad/s \
                         is over {SPEED_SHARE} x the safety layer's velocity_limit of {} rad/s",
                        self.velocity_limit
                    ));
                }
                let holds = spec.phases.is_some_and(|p| p.end_mode == EndMode::Hold);
                if holds && !self.holdable(model, offset, self.hold_motor_limit) {
                    return Err(format!(
                        "`offset` = {offset} rad cannot be held at the swing's end (end_mode \
                         hold) within {HOLD_SHARE} x the gentle motor limit of {} N m",
                        self.hold_motor_limit
                    ));
                }
                Ok(())
            }
            TaskKind::SwingUp { target_angle, .. } => {
                let (d_lo, d_hi) = SWING_UP_DURATION;
                if !(d_lo..=d_hi).contains(&spec.duration) {
                    return Err(format!(
                        "`duration` = {} s: a swing-up takes {d_lo} to {d_hi} s",
                        spec.duration
                    ));
                }
                // The targets the task's own motor holds at rest, from the upper half (and the
                // hold after it, within the gentle limit, can hold).
                let motor = spec.motor_limit.min(self.hold_motor_limit);
                let reach = (HOLD_SHARE * motor / model.mgl()).min(1.0).asin();
                let (t_lo, t_hi) = ((PI - reach).max(FRAC_PI_2).max(lo), (PI + reach).min(hi));
                if !(t_lo..=t_hi).contains(&target_angle) {
                    return Err(format!(
                        "`target_angle` = {target_angle} rad is not one a swing-up can reach and \
                         hold: it must be in [{t_lo:.3}, {t_hi:.3}] rad (at rest there within \
                         {HOLD_SHARE} x the motor limit of {motor} N m, inside {})",
                        self.where_allowed()
                    ));
                }
                Ok(())
            }
            TaskKind::Stop { .. } => Ok(()),
        }
    }

    /// The excitation's set point span.
    pub fn check_excite(&self, s: &ExciteSettings) -> Result<(), String> {
        let (lo, hi) = self.inside();
        let (a, b) = (s.center - s.sweep, s.center + s.sweep);
        if a < lo || b > hi {
            return Err(format!(
                "`offset` +- `amplitude` (the excitation's centre and sweep) = [{a:.3}, {b:.3}] \
                 rad leaves {}",
                self.where_allowed()
            ));
        }
        Ok(())
    }

    /// A solved plan's angles, of period `dt`: every one inside the joint's range.
    pub fn check_plan(&self, angles: &[f64], dt: f64) -> Result<(), String> {
        let (lo, hi) = self.range;
        match angles
            .iter()
            .enumerate()
            .find(|(_, a)| !(lo..=hi).contains(*a))
        {
            Some((k, a)) => Err(format!(
                "the plan would take the joint to {a:.3} rad at t = {:.3} s, past its range \
                 [{lo:.3}, {hi:.3}] rad (the plant bridge's safety.angle_min .. angle_max)",
                k as f64 * dt
            )),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::State;
    use crate::phases::PhaseSettings;
    use crate::preset::{Overrides, Preset};

    fn envelope() -> Envelope {
        Envelope::new(&SafetyConfig::default(), 30.0)
    }

    fn spec(preset: &str, o: Overrides) -> TaskSpec {
        Preset::builtin(preset).unwrap().to_spec(&o).unwrap()
    }

    #[test]
    fn the_papers_tasks_are_admitted() {
        let (e, m) = (envelope(), ModelParams::default());
        for f in [0.5, 2.0, 4.0] {
            let s = spec(
                "paper-deg",
                Overrides {
                    frequency: Some(f),
                    ..Default::default()
                },
            );
            e.check(
                &s.executed_from(State::zeros(), PhaseSettings::default()),
                &m,
            )
            .unwrap();
        }
        e.check(&spec("paper-swing-up", Overrides::default()), &m)
            .unwrap();
        e.check_excite(&ExciteSettings::default()).unwrap();
    }

    #[test]
    fn a_swing_up_target_it_cannot_hold_or_a_swing_past_the_range_is_refused_by_name() {
        let (e, m) = (envelope(), ModelParams::default());
        let up = |angle: f64, duration: Option<f64>| {
            e.check(
                &spec(
                    "paper-swing-up",
                    Overrides {
                        target_angle: Some(angle),
                        duration,
                        ..Default::default()
                    },
                ),
                &m,
            )
        };
        // 10 N m holds the arm from 2.635 rad up (0.8 x 10 of m g l 16.48 N m).
        assert!(up(2.72, None).is_ok());
        for bad in [-0.38, 1.2, 2.5, 3.5] {
            let err = up(bad, None).unwrap_err();
            assert!(
                err.contains("`target_angle`") && err.contains("2.635"),
                "{err}"
            );
        }
        assert!(up(3.0, Some(18.3)).unwrap_err().contains("`duration`"));
        let swing = |offset: f64, amplitude: f64, frequency: f64| {
            e.check(
                &spec(
                    "paper-deg",
                    Overrides {
                        offset: Some(offset),
                        amplitude: Some(amplitude),
                        frequency: Some(frequency),
                        ..Default::default()
                    },
                ),
                &m,
            )
        };
        assert!(swing(0.5, 0.3, 2.0).is_ok());
        assert!(swing(0.5, 1.5, 0.5)
            .unwrap_err()
            .contains("`offset` +- `amplitude`"));
        assert!(swing(0.5, 0.3, 6.0).unwrap_err().contains("`frequency`"));
        assert!(swing(2.5, 1.5, 0.2).unwrap_err().contains("leaves"));
        assert!(swing(0.5, 0.6, 4.9).unwrap_err().contains("peak speed"));
    }

    #[test]
    fn holdable_angles_need_the_motor_beyond_what_the_pam_gives() {
        let (e, m) = (envelope(), ModelParams::default());
        // Below theta_max the PAM holds the arm up to its limit there.
        assert!(e.holdable(&m, 1.0, 0.0));
        // Above it, the motor alone: 16.48 sin(2.0) = 15.0 N m.
        assert!(!e.holdable(&m, 2.0, 10.0) && e.holdable(&m, 2.0, 30.0));
        // The PAM only pulls: on the hanging side below 0, the motor alone.
        assert!(!e.holdable(&m, -0.8, 10.0) && e.holdable(&m, -0.8, 30.0));
    }

    #[test]
    fn a_plan_past_the_range_is_refused_at_its_first_step_out() {
        let e = envelope();
        let mut angles = vec![0.0; 10];
        assert!(e.check_plan(&angles, 0.004).is_ok());
        angles[7] = -1.2;
        let err = e.check_plan(&angles, 0.004).unwrap_err();
        assert!(err.contains("-1.200") && err.contains("t = 0.028"), "{err}");
    }
}
