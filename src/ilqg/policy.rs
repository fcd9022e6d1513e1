//! The time-varying affine policy a controller follows: `u = u_nom(k) + K(k) (x - x_nom(k))`.

use nalgebra::{SMatrix, SVector};

/// A planned trajectory with its feedback gains, sampled every `dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy<const NX: usize, const NU: usize> {
    dt: f64,
    states: Vec<SVector<f64, NX>>,
    controls: Vec<SVector<f64, NU>>,
    gains: Vec<SMatrix<f64, NU, NX>>,
}

impl<const NX: usize, const NU: usize> Policy<NX, NU> {
    /// `states` has one more entry than `controls` and `gains`.
    pub fn new(
        dt: f64,
        states: Vec<SVector<f64, NX>>,
        controls: Vec<SVector<f64, NU>>,
        gains: Vec<SMatrix<f64, NU, NX>>,
    ) -> Self {
        debug_assert_eq!(states.len(), controls.len() + 1);
        debug_assert_eq!(gains.len(), controls.len());
        Self {
            dt,
            states,
            controls,
            gains,
        }
    }

    /// Number of control steps.
    pub fn len(&self) -> usize {
        self.controls.len()
    }

    /// Whether the policy has no steps.
    pub fn is_empty(&self) -> bool {
        self.controls.is_empty()
    }

    /// The step that holds at time `t` since the start, or `None` past the end.
    pub fn step_at(&self, t: f64) -> Option<usize> {
        if t.is_nan() || t < 0.0 {
            return None;
        }
        let k = (t / self.dt + 1e-9).floor() as usize;
        (k < self.len()).then_some(k)
    }

    /// The nominal state at step k (0..=N).
    pub fn nominal_state(&self, k: usize) -> &SVector<f64, NX> {
        &self.states[k]
    }

    /// The nominal control at step k.
    pub fn nominal_control(&self, k: usize) -> &SVector<f64, NU> {
        &self.controls[k]
    }

    /// The gain at step k.
    pub fn gain(&self, k: usize) -> &SMatrix<f64, NU, NX> {
        &self.gains[k]
    }

    /// `u_nom(k) + K(k) (x - x_nom(k))`.
    pub fn control(&self, k: usize, x: &SVector<f64, NX>) -> SVector<f64, NU> {
        self.controls[k] + self.gains[k] * (x - self.states[k])
    }
}
