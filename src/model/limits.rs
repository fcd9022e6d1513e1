//! The PAM torque limit and saturation, eq. (11) (docs/model.md §5).

use super::params::LimitParams;

/// `tau_max(theta)` and the saturation `sat(tau, theta)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLimits {
    tau_p_max: f64,
    tau_p_base: f64,
    theta_max: f64,
    /// `tau_p_max / theta_max`, so that no division sits in the rollout's chain.
    per_rad: f64,
}

/// A saturated torque with its partial derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Saturated {
    /// The delivered torque.
    pub value: f64,
    /// d value / d tau.
    pub d_tau: f64,
    /// d value / d theta.
    pub d_theta: f64,
}

impl TorqueLimits {
    pub fn new(p: &LimitParams) -> Self {
        Self {
            tau_p_max: p.tau_p_max,
            tau_p_base: p.tau_p_base,
            theta_max: p.theta_max,
            per_rad: p.tau_p_max / p.theta_max,
        }
    }

    /// The end of the PAM's movable range [rad].
    pub fn theta_max(&self) -> f64 {
        self.theta_max
    }

    /// `tau_max(theta) = tau_p_max (theta_max - theta) / theta_max + tau_p_base` (eq. 11).
    #[inline]
    pub fn tau_max(&self, theta: f64) -> f64 {
        self.per_rad * (self.theta_max - theta) + self.tau_p_base
    }

    /// `d tau_max / d theta`.
    #[inline]
    pub fn tau_max_slope(&self) -> f64 {
        -self.per_rad
    }

    /// The upper end of the PAM torque target range and its slope in theta. Below
    /// theta_max it is tau_max(theta); beyond, where eq. (11) is not defined and no torque is
    /// delivered, it stays at tau_max(theta_max) = tau_p_base (continuous, never negative).
    #[inline]
    pub fn target_upper(&self, theta: f64) -> (f64, f64) {
        if theta < self.theta_max {
            (self.tau_max(theta), self.tau_max_slope())
        } else {
            (self.tau_p_base, 0.0)
        }
    }

    /// The delivered torque `min(max(tau, 0), tau_max(theta))`, 0 for theta >= theta_max.
    ///
    /// At the kinks `tau = 0` and `tau = tau_max` the derivative is the one from inside the
    /// range. The valve-step bounds keep the target in `[0, tau_max]`, so the optimizer sits
    /// exactly on a kink whenever a bound is active (a PAM at rest is at `tau = 0`); a
    /// derivative from outside would be zero there and the PAM could never be switched on.
    #[inline]
    pub fn saturate(&self, tau: f64, theta: f64) -> Saturated {
        if theta >= self.theta_max || tau < 0.0 {
            return Saturated {
                value: 0.0,
                d_tau: 0.0,
                d_theta: 0.0,
            };
        }
        let max = self.tau_max(theta);
        if tau > max {
            Saturated {
                value: max,
                d_tau: 0.0,
                d_theta: self.tau_max_slope(),
            }
        } else {
            Saturated {
                value: tau,
                d_tau: 1.0,
                d_theta: 0.0,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ModelParams;

    #[test]
    fn limit_values() {
        let l = TorqueLimits::new(&ModelParams::default().limits);
        assert!((l.tau_max(0.0) - 70.0).abs() < 1e-12);
        assert!((l.tau_max(std::f64::consts::FRAC_PI_2) - 20.0).abs() < 1e-12);
        assert_eq!(l.saturate(100.0, 0.0).value, 70.0);
        assert_eq!(l.saturate(-3.0, 0.5).value, 0.0);
        assert_eq!(l.saturate(10.0, 0.5).value, 10.0);
        assert_eq!(l.saturate(10.0, 1.6).value, 0.0);
        assert_eq!(l.target_upper(3.0).0, 20.0);
    }
}
