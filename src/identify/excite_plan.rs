//! The identification experiment as a plan the suite's controllers execute (the planner's
//! `excite` task): a smooth lead-in from the measured state to the set point's centre, the
//! experiment of [`super::excite`], the PAM released (the set point held while the pressure
//! ramps down to the regulator's minimum and the muscle empties), then a controlled end: the
//! set point lowered to the hanging arm and a settling time at rest there (docs/model.md
//! §12). The lead-in and the end keep the motor within the gentle limit.
//!
//! The experiment's motor law is a PD on the set point plus feed-forwards, which is the
//! motor stabilizer's law `tau_m = u_k + L_k (x - x_k)` with the state `x_k = [set point,
//! its rate, planned PAM torque]`, the gain row `[-stiffness, -damping, -1]` and
//! `u_k` = the set point's inertia, friction and gravity torques, minus the planned PAM
//! torque, plus the multisine. The PAM's planned torque
//! is what the nominal map gives for the experiment's pressure profile, lagged by the
//! nominal valve, at the set point; the pressure converter turns it back into (about) that
//! pressure profile. The experiment keeps it under eq. 11's limit at the set point (the
//! load cell reads the wire's tension, which the limit caps, and a capped row says nothing
//! of the map). The motor law subtracts the measured PAM torque, so the arm is held
//! whatever the PAM delivers.

use super::excite::Excitation;
use crate::model::{valve, ModelParams, PamMap};
use crate::phases::{quintic, PhaseSpan};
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
    /// Where the lead-in, the experiment and the end lie.
    pub span: PhaseSpan,
    /// |tau_m| in the lead-in and the end [N m].
    pub gentle_motor_limit: f64,
}

/// The lead-in's speed [rad/s] (on average) and its shortest length [s].
const LEAD_IN_SPEED: f64 = 0.3;
const LEAD_IN_MIN: f64 = 2.0;
/// At rest on the hanging arm before the plan ends [s].
const SETTLE: f64 = 1.0;
/// After the experiment, the set point held while the pressure ramps down over
/// [`RELEASE_RAMP`] to the regulator's minimum and the PAM empties: the motor still at the
/// experiment's limit, since it holds the arm against whatever the PAM still pulls [s].
const RELEASE: f64 = 3.0;
const RELEASE_RAMP: f64 = 0.5;

/// The plan of `excitation` from the measured state `x0` on `model` (the nominal one: what
/// the controllers assume). The lead-in moves the set point from `x0`'s angle to the
/// centre along a smooth step, with the PAM at the lowest pressure level; the motor stays
/// within `gentle_motor_limit` in the lead-in and the end.
pub fn excite_plan(
    excitation: &Excitation,
    model: &ModelParams,
    x0: &State,
    gentle_motor_limit: f64,
) -> ExcitePlan {
    let s = excitation.settings();
    let dt = model.dt;
    let start = if x0[0].is_finite() { x0[0] } else { s.center };
    let lead_in = (LEAD_IN_MIN).max((s.center - start).abs() / LEAD_IN_SPEED);
    let lead_steps = (lead_in / dt).round() as usize;
    let lead_in = lead_steps as f64 * dt;
    let experiment_steps = lead_steps + excitation.steps(dt);
    let experiment_end = experiment_steps + (RELEASE / dt).round() as usize;
    // The end: the PAM released, then from the experiment's last set point down to the
    // hanging arm.
    let last = excitation.set_point(excitation.steps(dt) as f64 * dt);
    let last_pressure = excitation.pressure(excitation.steps(dt) as f64 * dt);
    let floor = model.pam.regulator_min;
    let down = (LEAD_IN_MIN).max(last.0.abs() / LEAD_IN_SPEED);
    let down_steps = (down / dt).round() as usize;
    let down = down_steps as f64 * dt;
    let n = experiment_end + down_steps + (SETTLE / dt).round() as usize;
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
        } else if k < experiment_steps {
            let te = t - lead_in;
            sp.push(excitation.set_point(te));
            pressure.push(excitation.pressure(te));
        } else if k < experiment_end {
            let tr = (k - experiment_steps) as f64 * dt;
            sp.push(last);
            let ramp = (tr / RELEASE_RAMP).min(1.0);
            pressure.push(last_pressure + (floor - last_pressure) * ramp);
        } else {
            let td = (k - experiment_end) as f64 * dt;
            sp.push(quintic(last.0, last.1, 0.0, 0.0, down, td));
            pressure.push(floor);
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
        let in_experiment = (lead_steps..experiment_end).contains(&k);
        let multisine = if (lead_steps..experiment_steps).contains(&k) {
            excitation.multisine(t_exc)
        } else {
            0.0
        };
        let limit = if in_experiment {
            s.motor_limit
        } else {
            s.motor_limit.min(gentle_motor_limit)
        };
        let ff = inertia * accel + friction * rate - gs * mgl * theta.sin() - tau_p[k] + multisine;
        states.push(State::new(theta, rate, tau_p[k]));
        controls.push(Control::new(
            if beta != 0.0 {
                (tau_p[k + 1] - tau_p[k]) / beta
            } else {
                0.0
            },
            ff.clamp(-limit, limit),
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
        span: PhaseSpan {
            tracking_start: lead_steps,
            tracking_end: experiment_end,
            hold_at_end: false,
        },
        gentle_motor_limit: s.motor_limit.min(gentle_motor_limit),
    }
}
