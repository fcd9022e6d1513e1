//! Whether the arm is at rest, from its measured angle alone: over the last `window` seconds
//! the angle stayed within `spread`. A velocity threshold would not do over the hardware
//! path: the encoder's quantization (3e-4 rad a count at 250 Hz) alone puts 0.08 rad/s of
//! noise on a differentiated velocity, whereas the spread of the angle over a window is the
//! count itself.

use std::collections::VecDeque;

/// The default window [s] and spread [rad]: at most 0.02 rad/s on average over half a
/// second.
pub const WINDOW: f64 = 0.5;
pub const SPREAD: f64 = 0.01;

/// The recent angles.
#[derive(Debug, Clone)]
pub struct RestDetector {
    window: f64,
    spread: f64,
    samples: VecDeque<(f64, f64)>,
}

impl Default for RestDetector {
    fn default() -> Self {
        Self::new(WINDOW, SPREAD)
    }
}

impl RestDetector {
    /// At rest once the angle has stayed within `spread` [rad] for `window` [s].
    pub fn new(window: f64, spread: f64) -> Self {
        Self {
            window,
            spread,
            // 250 Hz over the window, and some room: no allocation while it runs.
            samples: VecDeque::with_capacity((window * 250.0) as usize + 16),
        }
    }

    /// A measured angle at time `t` [s]; non-finite values and times going backwards are
    /// ignored.
    pub fn push(&mut self, t: f64, theta: f64) {
        if !(t.is_finite() && theta.is_finite()) || self.samples.back().is_some_and(|b| t < b.0) {
            return;
        }
        self.samples.push_back((t, theta));
        while self
            .samples
            .get(1)
            .is_some_and(|&(t1, _)| t - t1 >= self.window)
        {
            self.samples.pop_front();
        }
    }

    /// Forgets the angles seen (the arm was moved on purpose since).
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// The angles of the window: `(min, max)`, when the samples cover the whole window.
    fn range(&self) -> Option<(f64, f64)> {
        let (first, last) = (self.samples.front()?, self.samples.back()?);
        if last.0 - first.0 < self.window - 1e-9 {
            return None;
        }
        Some(
            self.samples
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                    (lo.min(s.1), hi.max(s.1))
                }),
        )
    }

    /// Whether the angle has stayed within `spread` for the whole window.
    pub fn at_rest(&self) -> bool {
        self.range().is_some_and(|(lo, hi)| hi - lo <= self.spread)
    }

    /// Whether it is at rest within `tolerance` of `angle`.
    pub fn at_rest_near(&self, angle: f64, tolerance: f64) -> bool {
        self.at_rest()
            && self
                .range()
                .is_some_and(|(lo, hi)| lo >= angle - tolerance && hi <= angle + tolerance)
    }

    /// The latest angle.
    pub fn latest(&self) -> Option<f64> {
        self.samples.back().map(|s| s.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.004;
    const COUNT: f64 = std::f64::consts::TAU / 20000.0;

    fn run(d: &mut RestDetector, from: usize, to: usize, theta: impl Fn(f64) -> f64) {
        for k in from..to {
            let t = k as f64 * DT;
            d.push(t, theta(t));
        }
    }

    #[test]
    fn a_still_arm_read_through_an_encoder_is_at_rest_and_a_moving_one_is_not() {
        let mut d = RestDetector::default();
        // Dithering by one count about 0.3 rad, as a held arm over the hardware path.
        run(&mut d, 0, 100, |t| {
            0.3 + COUNT * ((t / DT) as i64 % 2) as f64
        });
        assert!(!d.at_rest(), "less than a window seen");
        run(&mut d, 100, 200, |t| {
            0.3 + COUNT * ((t / DT) as i64 % 2) as f64
        });
        assert!(d.at_rest());
        assert!(d.at_rest_near(0.3, 0.05) && !d.at_rest_near(0.5, 0.05));
        // Then swinging slowly by 0.1 rad at 0.5 Hz: not at rest.
        run(&mut d, 200, 400, |t| {
            0.3 + 0.1 * (std::f64::consts::PI * t).sin()
        });
        assert!(!d.at_rest());
        // A creep of 0.03 rad/s is not rest either.
        let mut c = RestDetector::default();
        run(&mut c, 0, 500, |t| 0.03 * t);
        assert!(!c.at_rest());
    }

    #[test]
    fn bad_samples_are_ignored_and_the_window_does_not_grow() {
        let mut d = RestDetector::default();
        run(&mut d, 0, 1000, |_| 1.0);
        d.push(f64::NAN, 1.0);
        d.push(5.0, f64::INFINITY);
        d.push(0.0, 9.0); // backwards in time
        assert!(d.at_rest_near(1.0, 1e-9));
        assert!(d.samples.len() <= (WINDOW / DT) as usize + 2);
        d.clear();
        assert!(!d.at_rest() && d.latest().is_none());
    }
}
