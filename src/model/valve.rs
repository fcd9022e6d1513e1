//! The valve lag of eq. (10): `tau_p[k+1] = tau_p[k] + beta u1[k]`.

use super::params::{ModelParams, ValveDiscretization};

/// The fraction of the way to its target that the PAM torque moves in one sample.
pub fn beta(params: &ModelParams) -> f64 {
    let ratio = params.dt / params.valve.time_constant;
    match params.valve.discretization {
        ValveDiscretization::Exact => 1.0 - (-ratio).exp(),
        ValveDiscretization::PaperPrint => 1.0 - ratio.exp(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_beta_is_the_step_response_of_the_lag() {
        let p = ModelParams::default();
        let b = beta(&p);
        assert!((b - (1.0 - (-0.01f64).exp())).abs() < 1e-15);
        // After 1 s (250 steps) a unit step reaches 1 - exp(-1/C).
        let mut tau = 0.0;
        for _ in 0..250 {
            tau += b * (1.0 - tau);
        }
        assert!((tau - (1.0 - (-1.0f64 / 0.4).exp())).abs() < 1e-12);
        let mut q = p;
        q.valve.discretization = ValveDiscretization::PaperPrint;
        assert!(beta(&q) < 0.0);
    }
}
