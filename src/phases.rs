//! Before and after a swing's task (docs/model.md §12): the lead-in from the arm's measured
//! state to the reference's start, and the controlled end after it. Both are segments of the
//! reference the optimizer plans along with the task, with the motor held to a limit a
//! person's knee can stand.
//!
//! - **Lead-in**: a quintic from the measured angle and rate to the swing's offset at rest,
//!   then the sinusoid faded in over whole periods (its amplitude times a smooth step), so
//!   that the lead-in ends exactly on the reference's start: the offset, moving at
//!   `amplitude * 2 pi f`.
//! - **End**: the sinusoid faded out over whole periods to the offset at rest, held there for
//!   `hold_time`, then (end mode `rest`) a quintic down to the hanging arm and a settling
//!   time at rest, after which the controllers go safe with nothing to drop; or (end mode
//!   `hold`) held at the offset after the plan, until the next plan.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What happens when a plan's task is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EndMode {
    /// Faded out, held, then lowered to the hanging arm at rest.
    #[default]
    Rest,
    /// Faded out and held at the final angle until the next plan.
    Hold,
}

impl EndMode {
    pub fn name(&self) -> &'static str {
        match self {
            EndMode::Rest => "rest",
            EndMode::Hold => "hold",
        }
    }
}

/// How an executed swing starts and ends.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhaseSettings {
    /// |tau_m| in the lead-in and the end [N m]. Default 30.
    pub lead_in_motor_limit: f64,
    /// The lead-in's move to the offset at this average speed, or in 1 s [rad/s]. Default 0.5.
    pub lead_in_speed: f64,
    /// The sinusoid fades in and out over at least this long, in whole periods [s] (> 0:
    /// without a fade the rate would jump by `amplitude * 2 pi f`). Default 1.
    pub fade_time: f64,
    pub end_mode: EndMode,
    /// Held at rest at the offset after the fade-out [s]. Default 1.
    pub hold_time: f64,
    /// The move down to the hanging arm at this average speed [rad/s]. Default 0.3.
    pub rest_speed: f64,
    /// At rest on the hanging arm before the plan ends (end mode `rest`) [s]. Default 1.
    pub settle_time: f64,
    /// An execution cut short that must brake (docs/model.md §13) decelerates at most this
    /// much [rad/s^2]. Default 8.
    pub stop_decel: f64,
}

impl Default for PhaseSettings {
    fn default() -> Self {
        Self {
            lead_in_motor_limit: 30.0,
            lead_in_speed: 0.5,
            fade_time: 1.0,
            end_mode: EndMode::Rest,
            hold_time: 1.0,
            rest_speed: 0.3,
            settle_time: 1.0,
            stop_decel: 8.0,
        }
    }
}

impl PhaseSettings {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        let range = |key: &str, v: f64, lo: f64, hi: f64, excl_lo: bool| {
            let ok = v.is_finite() && v <= hi && if excl_lo { v > lo } else { v >= lo };
            if ok {
                Ok(())
            } else {
                let open = if excl_lo { "(" } else { "[" };
                Err(format!(
                    "`{key}` = {v} is out of range: must be in {open}{lo}, {hi}]"
                ))
            }
        };
        range(
            "lead_in_motor_limit",
            self.lead_in_motor_limit,
            0.0,
            1e4,
            true,
        )?;
        range("lead_in_speed", self.lead_in_speed, 0.0, 10.0, true)?;
        range("fade_time", self.fade_time, 0.0, 30.0, true)?;
        range("hold_time", self.hold_time, 0.0, 60.0, false)?;
        range("rest_speed", self.rest_speed, 0.0, 10.0, true)?;
        range("settle_time", self.settle_time, 0.0, 60.0, false)?;
        range("stop_decel", self.stop_decel, 0.0, 1e3, true)
    }
}

/// Which part of an executed plan a step belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    LeadIn,
    Tracking,
    End,
    /// After the last step of a plan that holds its end.
    Hold,
}

impl Phase {
    pub fn name(&self) -> &'static str {
        match self {
            Phase::LeadIn => "lead-in",
            Phase::Tracking => "tracking",
            Phase::End => "end",
            Phase::Hold => "hold",
        }
    }
}

/// Where the phases of a plan of N steps lie: steps `[0, tracking_start)` are the lead-in,
/// `[tracking_start, tracking_end)` the task, `[tracking_end, N)` the controlled end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PhaseSpan {
    pub tracking_start: usize,
    pub tracking_end: usize,
    /// Whether the controllers keep holding the last step after the plan.
    pub hold_at_end: bool,
}

impl PhaseSpan {
    /// A plan that is all task (offline plans, the paper's).
    pub fn task_only(n: usize) -> Self {
        Self {
            tracking_start: 0,
            tracking_end: n,
            hold_at_end: false,
        }
    }

    /// The phase of step k.
    pub fn phase(&self, k: usize) -> Phase {
        if k < self.tracking_start {
            Phase::LeadIn
        } else if k < self.tracking_end {
            Phase::Tracking
        } else {
            Phase::End
        }
    }
}

/// `(angle, rate)` at `t` in `[0, duration]` of the quintic from `(p0, v0)` to `(p1, v1)`
/// with zero acceleration at both ends.
pub fn quintic(p0: f64, v0: f64, p1: f64, v1: f64, duration: f64, t: f64) -> (f64, f64) {
    if duration <= 0.0 {
        return (p1, v1);
    }
    let t = t.clamp(0.0, duration);
    let (d, d2, d3) = (duration, duration * duration, duration.powi(3));
    // p(t) = p0 + v0 t + c3 t^3 + c4 t^4 + c5 t^5, a(0) = 0, p(d) = p1, v(d) = v1, a(d) = 0.
    let h = p1 - p0 - v0 * d;
    let dv = v1 - v0;
    let c3 = (10.0 * h - 4.0 * dv * d) / d3;
    let c4 = (-15.0 * h + 7.0 * dv * d) / (d3 * d);
    let c5 = (6.0 * h - 3.0 * dv * d) / (d3 * d2);
    let p = p0 + v0 * t + c3 * t.powi(3) + c4 * t.powi(4) + c5 * t.powi(5);
    let v = v0 + 3.0 * c3 * t * t + 4.0 * c4 * t.powi(3) + 5.0 * c5 * t.powi(4);
    (p, v)
}

/// The smooth step `6 x^5 - 15 x^4 + 10 x^3` on [0, 1] and its derivative.
pub(crate) fn smooth_step(x: f64) -> (f64, f64) {
    let x = x.clamp(0.0, 1.0);
    (
        x * x * x * (10.0 + x * (-15.0 + 6.0 * x)),
        30.0 * x * x * (1.0 - x) * (1.0 - x),
    )
}

/// Appends the move from rest at `from` down to the hanging arm (a quintic at
/// `settings.rest_speed`, at least 1 s), the settle there, and the last sample (0, 0).
pub(crate) fn lower_and_settle(
    settings: &PhaseSettings,
    from: f64,
    dt: f64,
    r: &mut Vec<(f64, f64)>,
) {
    let steps = |t: f64| (t / dt).round() as usize;
    let down = if from.abs() < 0.01 {
        0.0
    } else {
        (from.abs() / settings.rest_speed).max(1.0)
    };
    let n_down = steps(down);
    let down = n_down as f64 * dt;
    for k in 0..n_down {
        r.push(quintic(from, 0.0, 0.0, 0.0, down, k as f64 * dt));
    }
    for _ in 0..steps(settings.settle_time) {
        r.push((0.0, 0.0));
    }
    r.push((0.0, 0.0));
}

/// A swing `offset + amplitude sin(2 pi f t)` with its lead-in and end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingPhases {
    pub offset: f64,
    pub amplitude: f64,
    pub frequency: f64,
    /// The task's own length [s].
    pub duration: f64,
}

/// A reference of N + 1 samples with its phases.
#[derive(Debug, Clone, PartialEq)]
pub struct PhasedReference {
    /// `(theta_ref, theta_dot_ref)` at k = 0..=N.
    pub reference: Vec<(f64, f64)>,
    pub span: PhaseSpan,
}

/// Whole periods of `frequency` lasting at least `min` [s] (0 when `min` is 0).
pub(crate) fn whole_periods(min: f64, frequency: f64) -> f64 {
    if min <= 0.0 || frequency <= 0.0 {
        return min.max(0.0);
    }
    (min * frequency).ceil() / frequency
}

impl SwingPhases {
    /// The reference at task time `t` (0 = the task's start).
    fn task(&self, t: f64) -> (f64, f64) {
        let w = 2.0 * PI * self.frequency;
        (
            self.offset + self.amplitude * (w * t).sin(),
            self.amplitude * w * (w * t).cos(),
        )
    }

    /// Appends the controlled end to `r`, the sinusoid continued from task time `t_end`:
    /// faded out over whole periods, held at the offset, then (end mode `rest`) lowered to the
    /// hanging arm and settled; and the last sample. Returns whether the end holds.
    pub(crate) fn end_from(
        &self,
        settings: &PhaseSettings,
        t_end: f64,
        dt: f64,
        r: &mut Vec<(f64, f64)>,
    ) -> bool {
        let steps = |t: f64| (t / dt).round() as usize;
        let w = 2.0 * PI * self.frequency;
        let n_fade = steps(whole_periods(settings.fade_time, self.frequency));
        let fade = n_fade as f64 * dt;
        for k in 0..n_fade {
            let tau = k as f64 * dt;
            let (e, de) = smooth_step(tau / fade);
            let ph = w * (t_end + tau);
            r.push((
                self.offset + self.amplitude * (1.0 - e) * ph.sin(),
                self.amplitude * (-de / fade * ph.sin() + (1.0 - e) * w * ph.cos()),
            ));
        }
        for _ in 0..steps(settings.hold_time) {
            r.push((self.offset, 0.0));
        }
        let hold_at_end = settings.end_mode == EndMode::Hold;
        if hold_at_end {
            r.push((self.offset, 0.0));
        } else {
            lower_and_settle(settings, self.offset, dt, r);
        }
        hold_at_end
    }

    /// The reference sampled at `dt` from the measured `(angle, rate)`: lead-in, task, end.
    pub fn reference(
        &self,
        settings: &PhaseSettings,
        from: (f64, f64),
        dt: f64,
    ) -> PhasedReference {
        let steps = |t: f64| (t / dt).round() as usize;
        let w = 2.0 * PI * self.frequency;
        let fade = whole_periods(settings.fade_time, self.frequency);
        let dist = (from.0 - self.offset).abs();
        // Already at rest on the offset: no move (the fade-in still starts the swing gently).
        let approach = if dist < 0.01 && from.1.abs() < 0.05 {
            0.0
        } else {
            (dist / settings.lead_in_speed).max(1.0)
        };
        let (n_approach, n_fade) = (steps(approach), steps(fade));
        let (approach, fade) = (n_approach as f64 * dt, n_fade as f64 * dt);
        let n_task = steps(self.duration);
        let mut r = Vec::with_capacity(n_approach + 2 * n_fade + n_task + 1);
        for k in 0..n_approach {
            r.push(quintic(
                from.0,
                from.1,
                self.offset,
                0.0,
                approach,
                k as f64 * dt,
            ));
        }
        // Faded in: the phase is such that the fade ends on the task's start.
        for k in 0..n_fade {
            let tau = k as f64 * dt;
            let (e, de) = smooth_step(tau / fade);
            let ph = w * (tau - fade);
            r.push((
                self.offset + self.amplitude * e * ph.sin(),
                self.amplitude * (de / fade * ph.sin() + e * w * ph.cos()),
            ));
        }
        let tracking_start = r.len();
        for k in 0..n_task {
            r.push(self.task(k as f64 * dt));
        }
        let tracking_end = r.len();
        let hold_at_end = self.end_from(settings, n_task as f64 * dt, dt, &mut r);
        PhasedReference {
            reference: r,
            span: PhaseSpan {
                tracking_start,
                tracking_end,
                hold_at_end,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quintic_meets_both_ends() {
        let (p, v) = quintic(0.2, -1.0, 0.6, 3.0, 2.0, 0.0);
        assert!((p - 0.2).abs() < 1e-12 && (v + 1.0).abs() < 1e-12);
        let (p, v) = quintic(0.2, -1.0, 0.6, 3.0, 2.0, 2.0);
        assert!(
            (p - 0.6).abs() < 1e-12 && (v - 3.0).abs() < 1e-12,
            "{p} {v}"
        );
        // The rate is the derivative of the angle.
        let h = 1e-6;
        let (a, _) = quintic(0.2, -1.0, 0.6, 3.0, 2.0, 0.7 - h);
        let (b, _) = quintic(0.2, -1.0, 0.6, 3.0, 2.0, 0.7 + h);
        let (_, v) = quintic(0.2, -1.0, 0.6, 3.0, 2.0, 0.7);
        assert!(((b - a) / (2.0 * h) - v).abs() < 1e-6);
    }

    #[test]
    fn the_reference_is_continuous_and_lands_on_the_task() {
        let dt = 0.004;
        let s = SwingPhases {
            offset: 0.644,
            amplitude: 0.25,
            frequency: 2.0,
            duration: 10.0,
        };
        for end_mode in [EndMode::Rest, EndMode::Hold] {
            let settings = PhaseSettings {
                end_mode,
                ..Default::default()
            };
            let p = s.reference(&settings, (0.0, 0.0), dt);
            let r = &p.reference;
            assert_eq!(p.span.tracking_end - p.span.tracking_start, 2500);
            assert_eq!(r[0], (0.0, 0.0));
            let start = r[p.span.tracking_start];
            assert!((start.0 - 0.644).abs() < 1e-12);
            assert!((start.1 - 0.25 * 4.0 * PI).abs() < 1e-9, "{start:?}");
            // No jump anywhere: each step moves by about its rate.
            for k in 1..r.len() {
                let moved = r[k].0 - r[k - 1].0;
                let mean_rate = 0.5 * (r[k].1 + r[k - 1].1);
                assert!(
                    (moved - mean_rate * dt).abs() < 1e-4,
                    "{end_mode:?} step {k}"
                );
                assert!((r[k].1 - r[k - 1].1).abs() < 0.5, "{end_mode:?} step {k}");
            }
            let last = *r.last().unwrap();
            match end_mode {
                EndMode::Rest => assert_eq!(last, (0.0, 0.0)),
                EndMode::Hold => assert_eq!(last, (0.644, 0.0)),
            }
            assert_eq!(p.span.hold_at_end, end_mode == EndMode::Hold);
        }
    }

    #[test]
    fn bad_settings_are_named() {
        let s = PhaseSettings {
            lead_in_motor_limit: -1.0,
            ..Default::default()
        };
        assert!(s.validate().unwrap_err().contains("`lead_in_motor_limit`"));
        let s = PhaseSettings {
            hold_time: f64::NAN,
            ..Default::default()
        };
        assert!(s.validate().unwrap_err().contains("`hold_time`"));
        assert!(PhaseSettings::default().validate().is_ok());
    }
}
