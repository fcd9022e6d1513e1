//! The controlled end of an execution cut short (a cancel, a stop, a preemption): which end
//! the arm gets from where it will be when the end starts, and its reference
//! (docs/model.md §13).
//!
//! - A swing (in its task, or in the fade-in of its lead-in) ends the way it would have
//!   ended: the sinusoid continued from where it is, faded out over whole periods, held at
//!   the offset, lowered to the hanging arm and settled (or held, end mode `hold`).
//! - Anything else (a swing still moving to its offset, a swing-up, the excite task, an arm
//!   held after its plan) comes to rest where it is, with a smooth brake to a stop, and is
//!   then lowered to the hanging arm at `rest_speed` and settled.
//! - A plan already in its controlled end, and ending at rest, is left to finish.
//!
//! Either way the whole plan is "end" steps: the motor stays within the gentle limit, in the
//! optimizer's bounds and in the motor stabilizer's clamp.

use crate::control::PlannedTrajectory;
use crate::cost::Weights;
use crate::model::{Control, HybridDynamics, ModelParams, State};
use crate::phases::{
    lower_and_settle, smooth_step, whole_periods, PhaseSettings, PhaseSpan, PhasedReference,
    SwingPhases,
};
use crate::task::{TaskKind, TaskSpec};

/// A stop that brakes (a swing-up, the excite task) ends within these angles [rad]: inside
/// the safety layer's default range by 0.1 rad below, up to the upright, so that it never
/// goes over the top nor into the range's braking.
pub const STOP_BAND: (f64, f64) = (
    crate::safety::config::DEFAULT_RANGE.0 + 0.1,
    std::f64::consts::PI,
);

/// The shortest brake [s] (already beyond the band: stop at once).
const MIN_BRAKE: f64 = 0.2;

/// A swing's sinusoid to fade out, continued from task time `task_time`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingFade {
    pub frequency: f64,
    pub amplitude: f64,
    pub offset: f64,
    /// The sinusoid's phase at the end's start is `2 pi frequency task_time`.
    pub task_time: f64,
}

/// Which controlled end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopKind {
    /// The plan is already ending at rest: nothing to add.
    Finish,
    /// The swing's own end from where it is.
    SwingEnd(SwingFade),
    /// A brake to a stop, then lowered to the hanging arm.
    ComeToRest,
}

/// A swing's `(frequency, amplitude, offset)`.
pub type SwingParams = (f64, f64, f64);

/// What is executing when the stop comes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Executing {
    /// The swing's `(frequency, amplitude, offset)`, `None` for other tasks.
    pub swing: Option<SwingParams>,
    pub span: PhaseSpan,
    /// The plan's steps.
    pub n: usize,
    pub dt: f64,
}

/// The end to give a plan whose step `k` is the first one the stop replaces (`None`: no plan
/// is executing, the arm is held or idle).
pub fn stop_kind(executing: Option<&Executing>, k: usize, settings: &PhaseSettings) -> StopKind {
    let Some(e) = executing else {
        return StopKind::ComeToRest;
    };
    if k >= e.n {
        // After the plan: a plan that ended at rest through its own end leaves the arm
        // hanging; one without an end (a swing-up held up by the LQR) or holding its end is
        // brought down.
        let ended_at_rest = !e.span.hold_at_end && e.span.tracking_end < e.n;
        return if ended_at_rest {
            StopKind::Finish
        } else {
            StopKind::ComeToRest
        };
    }
    if k >= e.span.tracking_end {
        return if e.span.hold_at_end {
            StopKind::ComeToRest
        } else {
            StopKind::Finish
        };
    }
    let Some((frequency, amplitude, offset)) = e.swing else {
        return StopKind::ComeToRest;
    };
    let at = |task_time: f64, amplitude: f64| {
        StopKind::SwingEnd(SwingFade {
            frequency,
            amplitude,
            offset,
            task_time,
        })
    };
    if k >= e.span.tracking_start {
        return at((k - e.span.tracking_start) as f64 * e.dt, amplitude);
    }
    // In the lead-in: its last `fade` seconds fade the sinusoid in (docs/model.md §12).
    let n_fade = (whole_periods(settings.fade_time, frequency) / e.dt).round() as usize;
    let fade = n_fade as f64 * e.dt;
    let fade_start = e.span.tracking_start.saturating_sub(n_fade);
    if n_fade > 0 && k >= fade_start {
        let tau = (k - fade_start) as f64 * e.dt;
        let (grown, _) = smooth_step(tau / fade);
        at(tau - fade, amplitude * grown)
    } else {
        StopKind::ComeToRest
    }
}

/// The reference of a controlled end from `from = (angle, rate)`, sampled at `dt`; its span
/// is all end (`tracking_start = tracking_end = 0`). `None` for [`StopKind::Finish`].
pub fn stop_reference(
    kind: &StopKind,
    settings: &PhaseSettings,
    from: (f64, f64),
    dt: f64,
) -> Option<PhasedReference> {
    let mut r = Vec::new();
    let hold_at_end = match kind {
        StopKind::Finish => return None,
        StopKind::SwingEnd(f) => {
            let swing = SwingPhases {
                offset: f.offset,
                amplitude: f.amplitude,
                frequency: f.frequency,
                duration: 0.0,
            };
            swing.end_from(settings, f.task_time, dt, &mut r)
        }
        StopKind::ComeToRest => {
            // v(t) = v0 (1 - 3 x^2 + 2 x^3): no overshoot, the peak deceleration is
            // 1.5 |v0| / T = stop_decel; the stop travels v0 T / 2. A fast arm would travel
            // far (0.09 v0^2: 8 rad at the 9.4 rad/s of a swing-up's last swing), so the
            // stop stays within STOP_BAND, braking harder where it must.
            let (p0, v0) = from;
            let mut brake = (1.5 * v0.abs() / settings.stop_decel).max(0.5);
            let (lo, hi) = STOP_BAND;
            let bound = if v0 > 0.0 { hi.max(p0) } else { lo.min(p0) };
            if v0 != 0.0 && (p0 + 0.5 * v0 * brake - bound) * v0.signum() > 0.0 {
                brake = (2.0 * (bound - p0) / v0).max(MIN_BRAKE);
            }
            let n = ((brake / dt).round() as usize).max(1);
            let brake = n as f64 * dt;
            let stop_at = p0 + 0.5 * v0 * brake;
            for k in 0..n {
                r.push(crate::phases::quintic(
                    p0,
                    v0,
                    stop_at,
                    0.0,
                    brake,
                    k as f64 * dt,
                ));
            }
            lower_and_settle(settings, stop_at, dt, &mut r);
            false
        }
    };
    Some(PhasedReference {
        reference: r,
        span: PhaseSpan {
            tracking_start: 0,
            tracking_end: 0,
            hold_at_end,
        },
    })
}

/// Where an arm that moves with no plan in force, measured at `measured_at` (`theta`,
/// `theta_dot`, PAM torque and pressure), will be at `t_s`: rolled forward under zero
/// commands as [`predicted_state`] does, its muscle's pressure held, so that its torque
/// state is the one that pressure stands for at the angle it will be at
/// ([`crate::model::measured_state`]: an empty muscle's state depends on the contraction).
pub fn free_state_at(
    model: &ModelParams,
    measured: (f64, f64, f64, f64),
    measured_at: f64,
    t_s: f64,
) -> State {
    let (theta, theta_dot, pam_torque, pressure) = measured;
    let x0 = crate::model::measured_state(model, theta, theta_dot, pam_torque, pressure);
    let x = predicted_state(&[], t_s, x0, measured_at, &HybridDynamics::new(model));
    let moved = crate::model::measured_state(model, x[0], x[1], pam_torque, pressure);
    State::new(x[0], x[1], if x0[2] < 0.0 { moved[2] } else { x[2] })
}

/// Where the arm will be at `t_s` while the controllers follow `plans` (in the order they
/// were sent; each takes over at its own start, as [`crate::control::PlanFollower`] does):
/// the model rolled forward from the arm as measured (`measured` at `measured_at`), step by
/// step, under the feed-forward and gains of the plan in force, `u_k + L_k (x - x_k)`, the
/// motor within the step's limit. (A plan's own state would be off by the arm's deviation
/// from it, and a new plan starting there would have its gains slam the arm onto it.)
/// With no plan at all the arm moves freely (the controllers command the PAM vented and the
/// motor off): the model rolled forward under zero commands, so that a plan to catch a
/// swinging arm starts where it will be. With plans, the roll-out stops where none has a
/// step (`measured` when none has one at `measured_at`).
pub fn predicted_state(
    plans: &[&PlannedTrajectory],
    t_s: f64,
    measured: State,
    measured_at: f64,
    dynamics: &HybridDynamics,
) -> State {
    let in_force = |t: f64| {
        plans
            .iter()
            .rev()
            .find(|p| p.start <= t + 1e-9)
            .and_then(|p| p.step_at(t))
    };
    let mut x = measured;
    let mut t = measured_at;
    let Some(dt) = plans.first().map(|p| p.dt) else {
        let dt = dynamics.dt();
        while t + 0.5 * dt < t_s {
            x = dynamics.step(&x, &Control::zeros());
            t += dt;
        }
        return x;
    };
    while t + 0.5 * dt < t_s {
        let Some(s) = in_force(t) else { break };
        let mut u = s.control + s.gain * s.deviation(&x);
        let m = s.motor_limit.unwrap_or(f64::INFINITY);
        u[1] = u[1].clamp(-m, m);
        x = dynamics.step(&x, &u);
        t += dt;
    }
    x
}

/// The task that ends what runs (`plans`: the plans sent, in order, each with its swing's
/// `(frequency, amplitude, offset)` if it is one; the one in force at `t_s` decides) from
/// plant time `t_s`, when the stop's plan takes over; `None` when the plan in force is
/// already ending at rest, or has ended so. It starts where the
/// arm will be then: the running plan's state at `t_s` (the controllers follow it until
/// then), predicted from the arm `measured` at plant time `measured_at`
/// ([`predicted_state`]); or `measured` when no plan covers `t_s`. `weights` and `motor_limit` are the
/// optimizer's (a swing preset's); the motor stays within `settings.lead_in_motor_limit`.
pub fn stop_task(
    plans: &[(&PlannedTrajectory, Option<SwingParams>)],
    t_s: f64,
    (measured, measured_at): (State, f64),
    dynamics: &HybridDynamics,
    weights: Weights,
    motor_limit: f64,
    settings: &PhaseSettings,
) -> Option<TaskSpec> {
    // The plan in force at t_s: the last one sent that has started by then.
    let running = plans.iter().rev().find(|(p, _)| p.start <= t_s + 1e-9);
    let all: Vec<&PlannedTrajectory> = plans.iter().map(|(p, _)| *p).collect();
    let x0 = predicted_state(&all, t_s, measured, measured_at, dynamics);
    let kind = match running {
        Some((plan, swing)) => {
            let k = ((t_s - plan.start) / plan.dt + 1e-6).floor().max(0.0) as usize;
            let executing = Executing {
                swing: *swing,
                span: plan.span,
                n: plan.len(),
                dt: plan.dt,
            };
            stop_kind(Some(&executing), k, settings)
        }
        None => StopKind::ComeToRest,
    };
    let fade = match kind {
        StopKind::Finish => return None,
        StopKind::SwingEnd(f) => Some(f),
        StopKind::ComeToRest => None,
    };
    Some(TaskSpec {
        kind: TaskKind::Stop { fade },
        duration: 0.0,
        weights,
        motor_limit,
        initial_state: Some(x0),
        phases: Some(*settings),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const DT: f64 = 0.004;

    fn swing_exec(tracking_start: usize, tracking_end: usize, n: usize) -> Executing {
        Executing {
            swing: Some((2.0, 0.3, 0.5)),
            span: PhaseSpan {
                tracking_start,
                tracking_end,
                hold_at_end: false,
            },
            n,
            dt: DT,
        }
    }

    #[test]
    fn a_swing_in_its_task_fades_out_from_where_it_is_and_ends_at_rest() {
        let s = PhaseSettings::default();
        let e = swing_exec(500, 3000, 4500);
        let kind = stop_kind(Some(&e), 1250, &s);
        let StopKind::SwingEnd(f) = kind else {
            panic!("{kind:?}")
        };
        assert!((f.task_time - 3.0).abs() < 1e-12 && f.amplitude == 0.3);
        // It starts on the swing's reference at that time, angle and rate.
        let w = 2.0 * PI * 2.0;
        let here = (0.5 + 0.3 * (w * 3.0).sin(), 0.3 * w * (w * 3.0).cos());
        let r = stop_reference(&kind, &s, here, DT).unwrap();
        assert!((r.reference[0].0 - here.0).abs() < 1e-9);
        assert!((r.reference[0].1 - here.1).abs() < 1e-9);
        // And ends hanging at rest, all "end" steps.
        assert_eq!(*r.reference.last().unwrap(), (0.0, 0.0));
        assert_eq!((r.span.tracking_start, r.span.tracking_end), (0, 0));
        // Continuous: no step in the reference larger than its rate allows.
        for p in r.reference.windows(2) {
            assert!((p[1].0 - p[0].0).abs() <= 0.3 * w * DT * 1.5 + 1e-9);
        }
    }

    #[test]
    fn with_no_plan_a_swinging_arm_is_predicted_where_it_swings_to() {
        let params = crate::model::ModelParams::default();
        let dynamics = HybridDynamics::new(&params);
        let (i, mu, mgl) = (params.arm.inertia, params.arm.friction, params.mgl());
        // The free pendulum, I th'' = -mu th' - mgl sin th, by fine RK4 steps.
        let free = |mut th: f64, mut w: f64, t: f64| {
            let f = |th: f64, w: f64| (w, (-mu * w - mgl * th.sin()) / i);
            let h = 1e-5;
            for _ in 0..(t / h).round() as usize {
                let k1 = f(th, w);
                let k2 = f(th + 0.5 * h * k1.0, w + 0.5 * h * k1.1);
                let k3 = f(th + 0.5 * h * k2.0, w + 0.5 * h * k2.1);
                let k4 = f(th + h * k3.0, w + h * k3.1);
                th += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                w += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            }
            (th, w)
        };
        for t in [0.1, 0.3] {
            let x = predicted_state(&[], t, State::new(0.5, 2.5, 0.0), 0.0, &dynamics);
            let (th, w) = free(0.5, 2.5, t);
            // Not the stale measurement: where the arm has swung (within the model's
            // first-order steps of dt).
            assert!(
                (x[0] - th).abs() < 0.01 && (x[1] - w).abs() < 0.05,
                "{t}: {x:?} {th} {w}"
            );
            assert!((x[0] - 0.5).abs() > 0.1, "{t}: {x:?}");
        }
    }

    #[test]
    fn which_end_depends_on_where_the_plan_is() {
        let s = PhaseSettings::default();
        let e = swing_exec(500, 3000, 4500);
        // In the fade-in (the last second of the lead-in): faded out from what has grown.
        match stop_kind(Some(&e), 400, &s) {
            StopKind::SwingEnd(f) => assert!(f.amplitude > 0.0 && f.amplitude < 0.3),
            k => panic!("{k:?}"),
        }
        // Still moving to the offset: brake and lower.
        assert_eq!(stop_kind(Some(&e), 100, &s), StopKind::ComeToRest);
        // Already in the controlled end: left to finish.
        assert_eq!(stop_kind(Some(&e), 3500, &s), StopKind::Finish);
        // After a plan that ended at rest: nothing to do.
        assert_eq!(stop_kind(Some(&e), 4600, &s), StopKind::Finish);
        // A swing-up (no end of its own), during it or held up after it, or nothing: brake
        // and lower.
        let up = Executing {
            swing: None,
            span: PhaseSpan::task_only(4500),
            ..e
        };
        assert_eq!(stop_kind(Some(&up), 1000, &s), StopKind::ComeToRest);
        assert_eq!(stop_kind(Some(&up), 4600, &s), StopKind::ComeToRest);
        assert_eq!(stop_kind(None, 0, &s), StopKind::ComeToRest);
    }

    #[test]
    fn a_fast_arm_brakes_harder_to_stop_within_the_band() {
        let s = PhaseSettings::default();
        // The swing-up's last swing at the bottom: 9.4 rad/s would travel 8 rad at 8 rad/s^2.
        for from in [(0.1, 9.4), (-0.1, -9.4), (3.3, 2.0)] {
            let r = stop_reference(&StopKind::ComeToRest, &s, from, DT).unwrap();
            let (lo, hi) = STOP_BAND;
            let (min, max) = r
                .reference
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
            // Beyond the band already (3.3 > pi): stopped within MIN_BRAKE.
            let slack = 0.5 * from.1.abs() * MIN_BRAKE + 1e-9;
            assert!(
                min >= lo.min(from.0) - slack && max <= hi.max(from.0) + slack,
                "{from:?}: the stop left the band: [{min}, {max}]"
            );
            assert_eq!(*r.reference.last().unwrap(), (0.0, 0.0));
        }
    }

    #[test]
    fn coming_to_rest_brakes_without_overshoot_then_lowers() {
        let s = PhaseSettings::default();
        // Within the band: braked at stop_decel.
        let from = (1.5, 3.0);
        let r = stop_reference(&StopKind::ComeToRest, &s, from, DT).unwrap();
        assert_eq!(r.reference[0], from);
        // The brake lasts whole steps.
        let brake = ((1.5 * 3.0 / s.stop_decel).max(0.5) / DT).round() * DT;
        let stop_at = 1.5 + 0.5 * 3.0 * brake;
        let peak = r.reference.iter().map(|p| p.0).fold(f64::MIN, f64::max);
        assert!(peak <= stop_at + 1e-6, "overshoot: {peak} > {stop_at}");
        // The rate never changes sign in the brake, and the deceleration stays within the limit.
        let n_brake = (brake / DT).round() as usize;
        for p in r.reference[..n_brake].windows(2) {
            assert!(p[1].1 >= -1e-9);
            assert!((p[1].1 - p[0].1).abs() / DT <= s.stop_decel * 1.01);
        }
        assert_eq!(*r.reference.last().unwrap(), (0.0, 0.0));
        // Lowered no faster than rest_speed on average.
        let n = r.reference.len() as f64;
        assert!(n * DT >= brake + stop_at / s.rest_speed);
    }
}
