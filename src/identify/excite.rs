//! The identification experiment: what the arm is made to do so that every fit has what
//! it needs (docs/model.md §10).
//!
//! - The motor holds the arm near a set point that sweeps the PAM's working range in a
//!   chirp (0.2 Hz rising to `chirp_end_hz`), so that velocity and acceleration are rich
//!   (inertia and friction) and the angle covers the range (gravity, and the contraction
//!   for the PAM map). The hold is a PD law plus the nominal gravity torque and minus the
//!   measured PAM torque, so the PAM's pull never throws the arm; a multisine is added on
//!   top (0.3 to 4 Hz).
//! - The PAM pressure alternates steps and ramps between pseudo-random levels: steps for the
//!   valve's time constant, ramps and levels for the force map across pressure. A level is
//!   a share of the span from `pressure_min` to the pressure at which the model's PAM would
//!   pull `limit_share` of eq. 11's limit at the set point (never above `pressure_max`):
//!   above it the wire carries the limit, not eq. 2's force, and the load cell would say
//!   nothing of the map.
//!
//! The motor command is clamped to `motor_limit`; the pressure never leaves its range.
//! Everything is a pure function of time and the measured state, so a run is reproducible.

use crate::model::params::{check_non_negative, check_positive, check_range};
use crate::model::{ModelParams, PamMap, ParamError, TorqueLimits};
use crate::plant::{Command, Measurement, Plant, PlantError};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Settings of the experiment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExciteSettings {
    /// Length [s].
    pub duration: f64,
    /// The set point's centre [rad].
    pub center: f64,
    /// The set point's half range [rad].
    pub sweep: f64,
    /// The chirp's final frequency [Hz].
    pub chirp_end_hz: f64,
    /// PD stiffness [N m/rad].
    pub stiffness: f64,
    /// PD damping [N m s/rad].
    pub damping: f64,
    /// The multisine's peak [N m].
    pub multisine: f64,
    /// The lowest and highest pressure level [MPa].
    pub pressure_min: f64,
    pub pressure_max: f64,
    /// How long each pressure step or ramp lasts [s].
    pub pressure_period: f64,
    /// The highest level's torque, as a share of eq. 11's limit at the set point.
    pub limit_share: f64,
    /// The motor command's bound [N m].
    pub motor_limit: f64,
    /// The levels' seed.
    pub seed: u64,
}

impl Default for ExciteSettings {
    fn default() -> Self {
        Self {
            duration: 60.0,
            center: 0.8,
            sweep: 0.3,
            chirp_end_hz: 1.0,
            stiffness: 150.0,
            damping: 10.0,
            multisine: 6.0,
            pressure_min: 0.1,
            pressure_max: 0.45,
            pressure_period: 1.5,
            limit_share: 0.9,
            motor_limit: 80.0,
            seed: 7,
        }
    }
}

impl ExciteSettings {
    /// Checks every value against the model; the error names the key.
    pub fn validate(&self, model: &ModelParams) -> Result<(), ParamError> {
        check_range(
            "excite.duration",
            self.duration,
            5.0,
            3600.0,
            "in [5, 3600] s",
        )?;
        check_range(
            "excite.center",
            self.center,
            -3.2,
            3.2,
            "in [-3.2, 3.2] rad",
        )?;
        check_non_negative("excite.sweep", self.sweep)?;
        check_range(
            "excite.chirp_end_hz",
            self.chirp_end_hz,
            0.2,
            5.0,
            "in [0.2, 5] Hz",
        )?;
        check_positive("excite.stiffness", self.stiffness)?;
        check_non_negative("excite.damping", self.damping)?;
        check_non_negative("excite.multisine", self.multisine)?;
        let p = &model.pam;
        check_range(
            "excite.pressure_min",
            self.pressure_min,
            p.regulator_min,
            p.regulator_max,
            "inside the regulator's range (pam.regulator_min .. pam.regulator_max)",
        )?;
        check_range(
            "excite.pressure_max",
            self.pressure_max,
            self.pressure_min,
            p.regulator_max,
            "in [excite.pressure_min, pam.regulator_max]",
        )?;
        check_range(
            "excite.pressure_period",
            self.pressure_period,
            0.1,
            60.0,
            "in [0.1, 60] s",
        )?;
        check_range(
            "excite.limit_share",
            self.limit_share,
            0.1,
            1.0,
            "in [0.1, 1]",
        )?;
        check_positive("excite.motor_limit", self.motor_limit)?;
        Ok(())
    }
}

/// The experiment, ready to be run.
#[derive(Debug, Clone)]
pub struct Excitation {
    s: ExciteSettings,
    mgl: f64,
    gravity_sign: f64,
    map: PamMap,
    limits: TorqueLimits,
    /// Each period's level, a share of the pressure span in [0, 1].
    levels: Vec<f64>,
    sines: Vec<(f64, f64)>,
}

/// Frequencies of the multisine [Hz], log-spaced.
const SINES: usize = 8;

impl Excitation {
    /// The experiment for `model` (its `m g l` is the hold's gravity feed-forward).
    pub fn new(settings: &ExciteSettings, model: &ModelParams) -> Result<Self, ParamError> {
        settings.validate(model)?;
        let count = (settings.duration / settings.pressure_period).ceil() as usize + 2;
        let mut state = settings
            .seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1);
        let mut levels = Vec::with_capacity(count);
        for _ in 0..count {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            levels.push((state >> 11) as f64 / (1u64 << 53) as f64);
        }
        // Schroeder phases keep the multisine's peak low.
        let sines = (0..SINES)
            .map(|i| {
                let f = 0.3 * (4.0f64 / 0.3).powf(i as f64 / (SINES - 1) as f64);
                (f, -PI * (i * (i + 1)) as f64 / SINES as f64)
            })
            .collect();
        Ok(Self {
            s: *settings,
            mgl: model.mgl(),
            gravity_sign: model.gravity_sign(),
            map: PamMap::new(&model.pam),
            limits: TorqueLimits::new(&model.limits),
            levels,
            sines,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &ExciteSettings {
        &self.s
    }

    /// The number of periods of `dt` the experiment lasts.
    pub fn steps(&self, dt: f64) -> usize {
        (self.s.duration / dt).round() as usize
    }

    /// The set point at time `t` and its velocity: a chirp from 0.2 Hz to `chirp_end_hz`,
    /// faded in and out over 2 s.
    pub fn set_point(&self, t: f64) -> (f64, f64) {
        let (f0, f1, d) = (0.2, self.s.chirp_end_hz, self.s.duration);
        let phase = 2.0 * PI * (f0 * t + (f1 - f0) * t * t / (2.0 * d));
        let freq = 2.0 * PI * (f0 + (f1 - f0) * t / d);
        let (fade, dfade) = fade(t, d, 2.0);
        (
            self.s.center + self.s.sweep * fade * phase.sin(),
            self.s.sweep * (fade * freq * phase.cos() + dfade * phase.sin()),
        )
    }

    /// The pressure command at time `t` [MPa]: period `i` of `pressure_period` holds level
    /// `i` when `i` is even; when it is odd it steps to level `i` and ramps from there to
    /// level `i + 1`, which the next period holds. A level is a share of the span from
    /// `pressure_min` to [`Excitation::pressure_cap`] at the set point.
    pub fn pressure(&self, t: f64) -> f64 {
        let x = (t / self.s.pressure_period).max(0.0);
        let i = (x.floor() as usize).min(self.levels.len() - 2);
        let frac = (x - i as f64).clamp(0.0, 1.0);
        let u = if i.is_multiple_of(2) {
            self.levels[i]
        } else {
            self.levels[i] + frac * (self.levels[i + 1] - self.levels[i])
        };
        let lo = self.s.pressure_min;
        let hi = self.pressure_cap(self.set_point(t).0).max(lo);
        (lo + u * (hi - lo)).clamp(self.s.pressure_min, self.s.pressure_max)
    }

    /// The highest pressure at angle `theta` [MPa]: the model's pressure for `limit_share`
    /// of eq. 11's limit there, at most `pressure_max`.
    pub fn pressure_cap(&self, theta: f64) -> f64 {
        let torque = self.s.limit_share * self.limits.saturate(f64::INFINITY, theta).value;
        self.map
            .pressure_for_torque(torque, theta)
            .value
            .min(self.s.pressure_max)
    }

    /// The multisine at time `t` [N m] (faded in and out with the set point's chirp).
    pub fn multisine(&self, t: f64) -> f64 {
        let (fade, _) = fade(t, self.s.duration, 2.0);
        self.sines
            .iter()
            .map(|(f, ph)| (2.0 * PI * f * t + ph).sin())
            .sum::<f64>()
            * self.s.multisine
            / SINES as f64
            * fade
    }

    /// The motor command at time `t`, from the measured angle, velocity and PAM torque.
    pub fn motor(&self, t: f64, theta: f64, theta_dot: f64, pam_torque: f64) -> f64 {
        let (sp, spd) = self.set_point(t);
        let gravity = -self.gravity_sign * self.mgl * sp.sin();
        let ms = self.multisine(t);
        let u = self.s.stiffness * (sp - theta) + self.s.damping * (spd - theta_dot) + gravity
            - pam_torque
            + ms;
        u.clamp(-self.s.motor_limit, self.s.motor_limit)
    }
}

/// One period of a run: what the sensors gave, and the command sent for the next period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub measured: Measurement,
    pub command: Command,
}

/// Runs the experiment on `plant` for its whole duration at period `dt`. `sensor` turns
/// each measurement into what the controllers see (quantization, a calibration), and the
/// motor law uses that.
pub fn run_on<P: Plant>(
    plant: &mut P,
    excitation: &Excitation,
    dt: f64,
    mut sensor: impl FnMut(Measurement) -> Measurement,
) -> Result<Vec<Sample>, PlantError> {
    let n = excitation.steps(dt);
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let m = sensor(plant.read()?);
        let t = k as f64 * dt;
        let command = Command {
            pressure: excitation.pressure(t),
            motor_torque: excitation.motor(t, m.theta, m.theta_dot, m.pam_torque),
        };
        plant.write(&command)?;
        plant.advance(dt)?;
        out.push(Sample {
            measured: m,
            command,
        });
    }
    Ok(out)
}

/// A smooth fade-in over `ramp` seconds at the start and fade-out at the end, and its rate.
fn fade(t: f64, duration: f64, ramp: f64) -> (f64, f64) {
    let s = |x: f64| {
        let x = x.clamp(0.0, 1.0);
        (x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x))
    };
    let (a, da) = s(t / ramp);
    let (b, db) = s((duration - t) / ramp);
    (a * b, da / ramp * b - a * db / ramp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stays_within_its_limits() {
        let m = ModelParams::default();
        let s = ExciteSettings::default();
        let e = Excitation::new(&s, &m).unwrap();
        for k in 0..e.steps(0.004) {
            let t = k as f64 * 0.004;
            let p = e.pressure(t);
            assert!((s.pressure_min..=s.pressure_max).contains(&p), "{p} at {t}");
            let u = e.motor(t, 0.0, 10.0, 70.0);
            assert!(u.abs() <= s.motor_limit, "{u}");
        }
    }

    /// Every pressure keeps the model's PAM inside eq. 11's limit at the set point, and the
    /// levels still span most of what is allowed there.
    #[test]
    fn the_pressure_stays_under_the_torque_limit() {
        let m = ModelParams::default();
        let s = ExciteSettings::default();
        let e = Excitation::new(&s, &m).unwrap();
        let (map, limits) = (PamMap::new(&m.pam), TorqueLimits::new(&m.limits));
        let mut highest: f64 = 0.0;
        for k in 0..e.steps(0.004) {
            let t = k as f64 * 0.004;
            let theta = e.set_point(t).0;
            let torque = map.torque_at(e.pressure(t), theta).value;
            let limit = limits.saturate(f64::INFINITY, theta).value;
            assert!(torque <= s.limit_share * limit + 1e-6, "{torque} at {t}");
            highest = highest.max(torque / limit);
        }
        assert!(
            highest > 0.8 * s.limit_share,
            "the levels reach only {highest}"
        );
    }

    #[test]
    fn the_pressure_steps_and_ramps() {
        let m = ModelParams::default();
        let s = ExciteSettings::default();
        let e = Excitation::new(&s, &m).unwrap();
        let dt = 0.004;
        let jumps = (1..e.steps(dt))
            .filter(|&k| {
                (e.pressure(k as f64 * dt) - e.pressure((k - 1) as f64 * dt)).abs() > 0.005
            })
            .count();
        // A step at the start of every odd period (a few levels may come out close), and
        // nothing else as fast: a ramp, or the set point moving the span, changes the
        // pressure by far less than 0.005 MPa a period.
        let periods = (s.duration / s.pressure_period) as usize;
        assert!(
            jumps >= periods / 2 - 5 && jumps <= periods / 2 + 1,
            "{jumps} steps in {periods} periods"
        );
    }

    #[test]
    fn a_bad_setting_is_named() {
        let m = ModelParams::default();
        let s = ExciteSettings {
            pressure_max: 0.9,
            ..Default::default()
        };
        let err = Excitation::new(&s, &m).unwrap_err().to_string();
        assert!(
            err.contains("excite.pressure_max") && err.contains("0.9"),
            "{err}"
        );
    }
}
