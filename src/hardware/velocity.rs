//! Joint velocity from encoder angles: a finite difference over the board's own timestamps,
//! smoothed by a first-order low-pass.
//!
//! `v_raw = (theta_k - theta_{k-1}) / (t_k - t_{k-1})`, then
//! `v_k = v_{k-1} + a (v_raw - v_{k-1})` with `a = 1 - exp(-dt / tau)`, `tau = 1 / (2 pi f_c)`:
//! the exact discretization of the lag for the actual sample spacing, so a late or missing
//! packet widens the step instead of mis-scaling it. For a signal well below the cutoff the
//! estimate lags the true velocity by about `dt / 2 + tau` (2 ms + 4 ms at 250 Hz, 40 Hz).

use crate::model::params::{check_range, ParamError};
use std::f64::consts::TAU;

/// The default cutoff [Hz].
pub const DEFAULT_CUTOFF_HZ: f64 = 40.0;

/// A filtered finite-difference velocity estimator. Allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityEstimator {
    /// The filter's time constant [s].
    tau: f64,
    /// The previous sample `(board_time_us, angle)`.
    last: Option<(u64, f64)>,
    velocity: f64,
}

impl Default for VelocityEstimator {
    fn default() -> Self {
        Self {
            tau: 1.0 / (TAU * DEFAULT_CUTOFF_HZ),
            last: None,
            velocity: 0.0,
        }
    }
}

impl VelocityEstimator {
    /// An estimator with cutoff `cutoff_hz` (finite, in (0, 1e5] Hz).
    pub fn new(cutoff_hz: f64) -> Result<Self, ParamError> {
        let mut v = Self::default();
        v.set_cutoff(cutoff_hz)?;
        Ok(v)
    }

    /// Changes the cutoff [Hz]; the current estimate is kept.
    pub fn set_cutoff(&mut self, cutoff_hz: f64) -> Result<(), ParamError> {
        check_range(
            "velocity_cutoff_hz",
            cutoff_hz,
            f64::MIN_POSITIVE,
            1e5,
            "finite, in (0, 1e5] Hz",
        )?;
        self.tau = 1.0 / (TAU * cutoff_hz);
        Ok(())
    }

    /// The cutoff [Hz].
    pub fn cutoff_hz(&self) -> f64 {
        1.0 / (TAU * self.tau)
    }

    /// Takes a sample and returns the velocity estimate [rad/s].
    ///
    /// - The first sample (after construction or [`reset`](Self::reset)) only sets the
    ///   reference: the estimate stays 0.
    /// - A sample whose time does not advance (a duplicate) is ignored: the previous
    ///   estimate is returned.
    /// - A sample whose time runs backwards (the board rebooted without a `reset`) restarts
    ///   the difference from it and keeps the current estimate.
    /// - A non-finite angle is ignored.
    pub fn update(&mut self, board_time_us: u64, angle: f64) -> f64 {
        if !angle.is_finite() {
            return self.velocity;
        }
        match self.last {
            None => self.last = Some((board_time_us, angle)),
            Some((t0, _)) if board_time_us < t0 => self.last = Some((board_time_us, angle)),
            Some((t0, _)) if board_time_us == t0 => {}
            Some((t0, a0)) => {
                let dt = (board_time_us - t0) as f64 * 1e-6;
                let raw = (angle - a0) / dt;
                let a = -(-dt / self.tau).exp_m1();
                self.velocity += a * (raw - self.velocity);
                self.last = Some((board_time_us, angle));
            }
        }
        self.velocity
    }

    /// The current estimate [rad/s].
    pub fn velocity(&self) -> f64 {
        self.velocity
    }

    /// Forgets everything (use after a board reboot or a long gap).
    pub fn reset(&mut self) {
        self.last = None;
        self.velocity = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 Hz sine sampled at 250 Hz, encoder-quantized: the estimate follows the true
    /// velocity delayed by dt/2 + tau within 2% of its amplitude.
    #[test]
    fn follows_a_sine() {
        let (amp, f, dt) = (1.0, 1.0, 0.004);
        let w = TAU * f;
        let q = TAU / 20_000.0;
        let mut est = VelocityEstimator::default();
        let lag = dt / 2.0 + 1.0 / (TAU * DEFAULT_CUTOFF_HZ);
        let mut worst: f64 = 0.0;
        for k in 0..1000 {
            let t = k as f64 * dt;
            let theta = (amp * (w * t).sin() / q).round() * q;
            let v = est.update((t * 1e6).round() as u64, theta);
            if t > 0.5 {
                worst = worst.max((v - amp * w * (w * (t - lag)).cos()).abs());
            }
        }
        assert!(worst < 0.02 * amp * w, "worst error {worst}");
    }

    #[test]
    fn first_sample_duplicates_and_reset() {
        let mut est = VelocityEstimator::new(1e4).unwrap();
        assert_eq!(est.update(1_000, 5.0), 0.0);
        let v = est.update(5_000, 5.004);
        assert!((v - 1.0).abs() < 1e-6, "{v}"); // the filter is nearly transparent
        assert_eq!(est.update(5_000, 7.0), v); // time did not advance: ignored
        assert_eq!(est.update(6_000, f64::NAN), v);
        est.reset();
        assert_eq!(est.velocity(), 0.0);
        assert_eq!(est.update(0, 1.0), 0.0);
    }

    #[test]
    fn reboot_restarts_the_difference() {
        let mut est = VelocityEstimator::new(1e4).unwrap();
        est.update(1_000_000, 0.0);
        let v = est.update(1_004_000, 0.004);
        // Board time restarts at 0: no huge spike from the time jump, estimate kept.
        assert_eq!(est.update(0, 0.008), v);
        let v2 = est.update(4_000, 0.012);
        assert!((v2 - 1.0).abs() < 1e-6, "{v2}");
    }

    #[test]
    fn step_response_has_the_cutoff_time_constant() {
        let fc = 10.0;
        let mut est = VelocityEstimator::new(fc).unwrap();
        assert!((est.cutoff_hz() - fc).abs() < 1e-9);
        let tau = 1.0 / (TAU * fc);
        est.update(0, 0.0);
        // Constant velocity 1 rad/s from t = 0: after tau the estimate is 1 - 1/e.
        let n = 1000;
        let dt_us = (tau * 1e6 / n as f64).round() as u64;
        let mut v = 0.0;
        for k in 1..=n {
            let t = k as u64 * dt_us;
            v = est.update(t, t as f64 * 1e-6);
        }
        assert!((v - (1.0 - (-1.0f64).exp())).abs() < 2e-3, "{v}");
    }

    #[test]
    fn bad_cutoff_is_named() {
        for bad in [0.0, -1.0, f64::NAN, 1e9] {
            let e = VelocityEstimator::new(bad).unwrap_err().to_string();
            assert!(e.contains("velocity_cutoff_hz"), "{e}");
        }
    }
}
