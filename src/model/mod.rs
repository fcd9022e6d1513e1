//! The PE hybrid arm model (docs/model.md §1-§6).
//!
//! - [`params`]: the typed, validated model parameters (`params/model.yaml`).
//! - [`pam`]: the PAM force map, forward (eq. 2) and inverse (eq. 6), with laxity and tendon spring.
//! - [`limits`]: the PAM torque limit and saturation (eq. 11).
//! - [`valve`]: the valve lag factor of eq. 10.
//! - [`dynamics`]: the planner's discrete dynamics (eq. 12) with analytic derivatives.

pub mod dynamics;
pub mod limits;
pub mod pam;
pub mod params;
pub mod valve;

pub use dynamics::{HybridDynamics, JacobianEntries};
pub use limits::TorqueLimits;
pub use pam::PamMap;
pub use params::{ModelParams, ParamError};

/// Planner state `x = [theta, theta_dot, tau_p]` (rad, rad/s, N m).
pub type State = nalgebra::SVector<f64, 3>;
/// Planner control `u = [u1, tau_m]`: the valve step (N m) and the motor torque (N m).
pub type Control = nalgebra::SVector<f64, 2>;

/// The planner state of an arm measured at `theta`, `theta_dot` with PAM torque `pam_torque`
/// at pressure `pressure`: `tau_p` is the torque the pressure stands for
/// ([`PamMap::lag_torque`]) where that is negative (the muscle too empty for its wire to
/// pull, so a plan from it waits, as the arm does, while the valve fills it), and the
/// delivered torque otherwise. Chosen by the pressure, so that a slack wire's load-cell
/// noise does not move it; a non-finite pressure gives the delivered torque.
pub fn measured_state(
    model: &ModelParams,
    theta: f64,
    theta_dot: f64,
    pam_torque: f64,
    pressure: f64,
) -> State {
    let lag = PamMap::new(&model.pam).lag_torque(pressure, theta);
    let tau_p = if lag < 0.0 { lag } else { pam_torque.max(0.0) };
    State::new(theta, theta_dot, tau_p)
}
