//! Zero-phase low-pass filtering and differentiation of sampled signals (as scipy's
//! `filtfilt` with a second-order Butterworth section): the signal is filtered forward and
//! backward, so the result has no phase lag and the magnitude response squared.
//!
//! The identification filters every signal of one regression with the same filter. The
//! filter and the differences are linear and time-invariant, so a linear equation between
//! the raw signals (the equation of motion) holds between the filtered ones too.

/// A second-order Butterworth low-pass section (bilinear transform).
#[derive(Debug, Clone, Copy)]
struct Biquad {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
}

impl Biquad {
    fn butterworth(cutoff_hz: f64, sample_hz: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz / sample_hz).tan();
        let s2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + s2 * k + k * k);
        let b0 = k * k * norm;
        Self {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (k * k - 1.0) * norm,
            a2: (1.0 - s2 * k + k * k) * norm,
        }
    }

    /// Filters `x` in place, starting from the steady state of a constant `x[0]`.
    fn run(&self, x: &mut [f64]) {
        let Some(&x0) = x.first() else { return };
        let mut z2 = (self.b2 - self.a2) * x0;
        let mut z1 = (1.0 - self.b0) * x0;
        for v in x.iter_mut() {
            let u = *v;
            let y = self.b0 * u + z1;
            z1 = self.b1 * u - self.a1 * y + z2;
            z2 = self.b2 * u - self.a2 * y;
            *v = y;
        }
    }
}

/// The signal low-passed at `cutoff_hz` forward and backward (zero phase). The ends are
/// padded by odd reflection, as `filtfilt` does, so that they start settled.
pub fn zero_phase_lowpass(x: &[f64], cutoff_hz: f64, sample_hz: f64) -> Vec<f64> {
    let n = x.len();
    if n < 3 {
        return x.to_vec();
    }
    let f = Biquad::butterworth(cutoff_hz, sample_hz);
    let pad = ((3.0 * sample_hz / cutoff_hz).ceil() as usize).min(n - 1);
    let mut y = Vec::with_capacity(n + 2 * pad);
    y.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
    y.extend_from_slice(x);
    y.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    f.run(&mut y);
    y.reverse();
    f.run(&mut y);
    y.reverse();
    y[pad..pad + n].to_vec()
}

/// The first derivative by central differences (one-sided at the ends).
pub fn derivative(x: &[f64], dt: f64) -> Vec<f64> {
    let n = x.len();
    if n < 2 {
        return vec![0.0; n];
    }
    (0..n)
        .map(|k| match k {
            0 => (x[1] - x[0]) / dt,
            k if k == n - 1 => (x[k] - x[k - 1]) / dt,
            k => (x[k + 1] - x[k - 1]) / (2.0 * dt),
        })
        .collect()
}

/// The second derivative by central differences (0 at the ends).
pub fn second_derivative(x: &[f64], dt: f64) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|k| {
            if k == 0 || k + 1 >= n {
                0.0
            } else {
                (x[k + 1] - 2.0 * x[k] + x[k - 1]) / (dt * dt)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_slow_signals_without_phase_and_removes_fast_ones() {
        let fs = 250.0;
        let n = 2500;
        let slow: Vec<f64> = (0..n)
            .map(|k| (2.0 * std::f64::consts::PI * 1.0 * k as f64 / fs).sin())
            .collect();
        let fast: Vec<f64> = (0..n)
            .map(|k| 0.5 * (2.0 * std::f64::consts::PI * 60.0 * k as f64 / fs).sin())
            .collect();
        let sum: Vec<f64> = slow.iter().zip(&fast).map(|(a, b)| a + b).collect();
        let y = zero_phase_lowpass(&sum, 10.0, fs);
        // |H(1 Hz)|^2 at a 10 Hz cutoff is 1 - 1e-4; no lag at all.
        let worst = (100..n - 100)
            .map(|k| (y[k] - slow[k]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 2e-3, "{worst}");
    }

    #[test]
    fn a_constant_stays_constant_to_the_ends() {
        let y = zero_phase_lowpass(&[3.0; 50], 5.0, 250.0);
        assert!(y.iter().all(|v| (v - 3.0).abs() < 1e-12), "{y:?}");
    }

    #[test]
    fn differences_of_a_parabola_are_exact() {
        let dt = 0.004;
        let x: Vec<f64> = (0..20).map(|k| 1.5 * (k as f64 * dt).powi(2)).collect();
        let v = derivative(&x, dt);
        let a = second_derivative(&x, dt);
        for k in 1..19 {
            assert!((v[k] - 3.0 * k as f64 * dt).abs() < 1e-9);
            assert!((a[k] - 3.0).abs() < 1e-6);
        }
    }
}
