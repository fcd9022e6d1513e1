//! The identification experiment as a plan the suite's controllers execute (the planner's
//! `excite` task): a smooth lead-in from the measured state to the set point's centre, then
//! the experiment of [`super::excite`].
//!
//! The experiment's motor law is a PD on the set point plus feed-forwards, which is the
//! motor stabilizer's law `tau_m = u_k + L_k (x - x_k)` with the state `x_k = [set point,
//! its rate, planned PAM torque]`, the gain row `[-stiffness, -damping, -1]` and
//! `u_k` = the set point's inertia, friction and gravity torques, minus the planned PAM
//! torque, plus the multisine. The PAM's planned torque
//! is what the nominal map gives for the experiment's pressure profile, lagged by the
//! nominal valve, at the set point; the pressure converter turns it back into (about) that
//! pressure profile. It is not held inside the torque limit of eq. 11: the load cell
//! measures the wire's force whatever the limit, and the map needs the pressures above
//! it (inside the limit they span only 0.1 to about 0.26 MPa at the centre, and the fit
//! of laxity, scale and stiffness is then poorly conditioned). The motor law subtracts the
//! measured PAM torque, so the arm is held whatever the PAM delivers.

use super::excite::Excitation;
use crate::model::{valve, ModelParams, PamMap};
use crate::{Control, State};
use nalgebra::Matrix2x3;

/// The experiment, step by step, as the controllers follow it.
#[derive(Debug, Clone, PartialEq)]
pub struct ExcitePlan {
    pub dt: f64,
    /// x_k = [set point, its rate, planned PAM torque].
    pub states: Vec<State>,
    /// u_k = [valve step, motor feed-forward].
    pub controls: Vec<Control>,
    /// L_k.
    pub gains: Vec<Matrix2x3<f64>>,
    /// (theta_ref, theta_dot_ref) = the set point.
    pub reference: Vec<(f64, f64)>,
    /// The lead-in's length [s].
    pub lead_in: f64,
}

/// The lead-in's speed [rad/s] (on average) and its shortest length [s].
const LEAD_IN_SPEED: f64 = 0.3;
const LEAD_IN_MIN: f64 = 2.0;

/// The plan of `excitation` from the measured state `x0` on `model` (the nominal one: what
/// the controllers assume). The lead-in moves the set point from `x0`'s angle to the
/// centre along a smooth step, with the PAM at the lowest pressure level.
pub fn excite_plan(excitation: &Excitation, model: &ModelParams, x0: &State) -> ExcitePlan {
    let s = excitation.settings();
    let dt = model.dt;
    let start = if x0[0].is_finite() { x0[0] } else { s.center };
    let lead_in = (LEAD_IN_MIN).max((s.center - start).abs() / LEAD_IN_SPEED);
    let lead_steps = (lead_in / dt).round() as usize;
    let lead_in = lead_steps as f64 * dt;
    let n = lead_steps + excitation.steps(dt);
    let map = PamMap::new(&model.pam);
    let beta = valve::beta(model);
    let r = model.pam.pulley_radius;
    let (mgl, gs) = (model.mgl(), model.gravity_sign());
    let (inertia, friction) = (model.arm.inertia, model.arm.friction);
    // The set point and the pressure profile, step by step.
    let mut sp = Vec::with_capacity(n + 1);
    let mut pressure = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t = k as f64 * dt;
        if k < lead_steps {
            let x = t / lead_in;
            let (h, dh) = (x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x) / lead_in);
            sp.push((start + (s.center - start) * h, (s.center - start) * dh));
            pressure.push(s.pressure_min);
        } else {
            let te = t - lead_in;
            sp.push(excitation.set_point(te));
            pressure.push(excitation.pressure(te));
        }
    }
    // The nominal valve's lag on the pressure, from the pressure that holds x0's torque.
    let mut lagged = map
        .pressure_for_torque(x0[2].max(0.0), start)
        .value
        .clamp(model.pam.regulator_min, model.pam.regulator_max);
    let mut tau_p = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let f = map.force_at(lagged, sp[k].0).value;
        tau_p.push(r * f);
        lagged += (1.0 - (-dt / model.valve.time_constant).exp()) * (pressure[k] - lagged);
    }
    let mut states = Vec::with_capacity(n);
    let mut controls = Vec::with_capacity(n);
    let mut gains = Vec::with_capacity(n);
    for k in 0..n {
        let (theta, rate) = sp[k];
        let accel = (sp[k + 1].1 - rate) / dt;
        let t_exc = (k as f64 * dt - lead_in).max(0.0);
        let multisine = if k < lead_steps {
            0.0
        } else {
            excitation.multisine(t_exc)
        };
        let ff = inertia * accel + friction * rate - gs * mgl * theta.sin() - tau_p[k] + multisine;
        states.push(State::new(theta, rate, tau_p[k]));
        controls.push(Control::new(
            if beta != 0.0 {
                (tau_p[k + 1] - tau_p[k]) / beta
            } else {
                0.0
            },
            ff.clamp(-s.motor_limit, s.motor_limit),
        ));
        gains.push(Matrix2x3::new(
            0.0,
            0.0,
            0.0,
            -s.stiffness,
            -s.damping,
            -1.0,
        ));
    }
    ExcitePlan {
        dt,
        states,
        controls,
        gains,
        reference: sp[..n].to_vec(),
        lead_in,
    }
}
