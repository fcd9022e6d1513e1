//! A cancel or stop in the middle of an execution, in closed loop on the simulated arm
//! without middleware (docs/model.md §13): the controllers follow the running plan until
//! the stop's plan takes over at its start, and that plan brings the arm to rest hanging,
//! within the gentle motor limit, without dropping it.

use pe_hybrid::control::closed_loop::{self, LoopSample};
use pe_hybrid::control::{MotorSettings, PamPiGains};
use pe_hybrid::model::{ModelParams, State};
use pe_hybrid::phases::PhaseSettings;
use pe_hybrid::plan::{plan, Plan};
use pe_hybrid::plant::{SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::stopping::stop_task;
use pe_hybrid::task::TaskKind;

/// The stop's plan takes over this long after the stop comes (the planner's execute_lead).
const LEAD: f64 = 0.2;

struct Stopped {
    run: Vec<LoopSample>,
    stop: Plan,
    /// Plant time the stop's plan starts.
    t_s: f64,
}

fn cancel(preset: &str, frequency: Option<f64>, at: impl Fn(&Plan) -> f64) -> Stopped {
    let model = ModelParams::default();
    let phases = PhaseSettings::default();
    let p = Preset::builtin(preset).unwrap();
    let mut spec = p
        .to_spec(&Overrides {
            frequency,
            ..Default::default()
        })
        .unwrap();
    spec.initial_state = Some(State::zeros());
    if frequency.is_some() {
        spec.phases = Some(phases);
    }
    let running = plan(&model, &spec, &p.solver, |_| {}).unwrap();
    let exec = running.executable(1, 0.0);
    let t_stop = at(&running);
    let t_s = t_stop + LEAD;
    let swing = spec.kind.swing();
    // The planner ends every task with its swing preset's weights and motor limit (the
    // swing-up's own 10 N m is its task's, not the arm's).
    // The arm as the planner sees it when the stop comes: a first run up to then.
    let mut plant = SimPlant::new(&model, &SimConfig::default());
    let upto = (t_stop / model.dt).round() as usize;
    let before = closed_loop::run(
        &mut plant,
        &model,
        &exec,
        PamPiGains::default(),
        MotorSettings::default(),
        upto,
    )
    .unwrap();
    let seen = before.last().unwrap();
    let measured = State::new(seen.theta, seen.theta_dot, seen.pam_torque);
    let base = Preset::builtin("paper-deg").unwrap();
    let base_spec = base.to_spec(&Overrides::default()).unwrap();
    let stop_spec = stop_task(
        &[(&exec, swing)],
        t_s,
        (measured, seen.t),
        &pe_hybrid::model::HybridDynamics::new(&model),
        base_spec.weights,
        base_spec.motor_limit,
        &phases,
    )
    .expect("the plan is not already ending");
    let stop = plan(&model, &stop_spec, &base.solver, |_| {}).unwrap();
    let n_stop = stop.solution.controls.len();
    let steps = (t_s / model.dt).round() as usize + n_stop + 250;
    let mut plant = SimPlant::new(&model, &SimConfig::default());
    let run = closed_loop::run_plans(
        &mut plant,
        &model,
        &[(f64::NEG_INFINITY, exec), (t_stop, stop.executable(2, t_s))],
        PamPiGains::default(),
        MotorSettings::default(),
        steps,
    )
    .unwrap();
    Stopped { run, stop, t_s }
}

/// Checks the arm after the stop's plan took over: on its reference, never speeding up,
/// within the gentle motor limit, and at rest hanging at its end.
/// `on`: what the arm's angle is held to, the end's reference or (where the reference asks
/// more than the gentle motor limit gives, a hard brake) the end's plan, which the
/// controllers follow.
#[derive(PartialEq)]
enum HeldTo {
    Reference,
    Plan,
}

fn check_brought_to_rest(s: &Stopped, what: &str, on: HeldTo, within: f64) {
    let dt = s.stop.dt;
    let k_s = (s.t_s / dt).round() as usize;
    let n = s.stop.solution.controls.len();
    let mut max_err: f64 = 0.0;
    // A dropped arm speeds up: never faster than when the stop came or than the stop's
    // reference asks (its brake, its move down), by more than 0.5 rad/s.
    let (mut max_speed, mut ref_speed): (f64, f64) = (0.0, 0.0);
    let mut max_motor: f64 = 0.0;
    for k in 0..n {
        let x = &s.run[k_s + k];
        let r = s.stop.reference[k];
        let target = if on == HeldTo::Plan {
            s.stop.solution.states[k][0]
        } else {
            r.0
        };
        max_err = max_err.max((x.theta - target).abs());
        max_speed = max_speed.max(x.theta_dot.abs());
        ref_speed = ref_speed.max(r.1.abs());
        max_motor = max_motor.max(x.motor_torque.abs());
    }
    let last = s.run.last().unwrap();
    let start = &s.run[k_s];
    let x0 = s.stop.solution.states[0];
    eprintln!(
        "{what}: at the splice the arm is {:.4} rad, {:.3} rad/s off the stop plan's start",
        start.theta - x0[0],
        start.theta_dot - x0[1]
    );
    eprintln!(
        "{what}: stop plan {:.1} s, max |theta - {}| {max_err:.4} rad, max speed {max_speed:.3} rad/s (at the splice {:.3}, the reference's max {ref_speed:.3}), \
         max |tau_m| {max_motor:.1} N m, end theta {:.4} rate {:.4}",
        n as f64 * dt,
        if on == HeldTo::Plan { "plan" } else { "ref" },
        s.run[k_s].theta_dot.abs(),
        last.theta,
        last.theta_dot
    );
    assert!(
        max_err < within,
        "{what}: {max_err} rad off the stop's {}",
        if on == HeldTo::Plan {
            "plan"
        } else {
            "reference"
        }
    );
    let allowed = s.run[k_s].theta_dot.abs().max(ref_speed) + 0.5;
    assert!(
        max_speed <= allowed,
        "{what}: sped up to {max_speed} rad/s (> {allowed}): dropped"
    );
    assert!(
        max_motor <= 30.0 + 1e-9,
        "{what}: motor {max_motor} N m over the gentle 30"
    );
    assert!(
        last.theta.abs() < 0.05 && last.theta_dot.abs() < 0.05,
        "{what}: not at rest hanging: {last:?}"
    );
}

#[test]
fn a_swing_canceled_in_its_task_fades_out_and_is_lowered_to_rest() {
    let s = cancel("paper-deg", Some(2.0), |p| {
        (p.span.tracking_start as f64 + 0.3 * (p.span.tracking_end - p.span.tracking_start) as f64)
            * p.dt
    });
    assert!(matches!(s.stop.spec.kind, TaskKind::Stop { fade: Some(_) }));
    check_brought_to_rest(
        &s,
        "2 Hz swing canceled in its task",
        HeldTo::Reference,
        0.1,
    );
}

#[test]
fn a_swing_up_stopped_on_its_way_up_brakes_and_is_lowered_to_rest() {
    let s = cancel("paper-swing-up", None, |p| {
        0.6 * p.solution.controls.len() as f64 * p.dt
    });
    assert!(matches!(s.stop.spec.kind, TaskKind::Stop { fade: None }));
    check_brought_to_rest(&s, "swing-up stopped at 60 %", HeldTo::Reference, 0.1);
}

#[test]
fn a_swing_up_stopped_at_its_fastest_stops_within_the_band_and_is_lowered_to_rest() {
    // The takeover at the fastest step of the swing-up's second half (its last swing through
    // the bottom): braking at stop_decel would carry it over the top.
    let s = cancel("paper-swing-up", None, |p| {
        let n = p.solution.controls.len();
        let k = (n / 2..n)
            .max_by(|&a, &b| {
                let (va, vb) = (p.solution.states[a][1].abs(), p.solution.states[b][1].abs());
                va.total_cmp(&vb)
            })
            .unwrap();
        k as f64 * p.dt - LEAD
    });
    let top = s
        .run
        .iter()
        .filter(|x| x.t >= s.t_s)
        .map(|x| x.theta)
        .fold(f64::MIN, f64::max);
    let (lo, hi) = pe_hybrid::stopping::STOP_BAND;
    let low = s
        .run
        .iter()
        .filter(|x| x.t >= s.t_s)
        .map(|x| x.theta)
        .fold(f64::MAX, f64::min);
    eprintln!("swing-up stopped at its fastest: the arm stayed in [{low:.3}, {top:.3}] rad");
    assert!(
        top <= hi + 0.1 && low >= lo - 0.1,
        "left the band: [{low}, {top}]"
    );
    // Stopping within the band from 7 rad/s is a hard brake at the gentle 30 N m: the arm
    // falls 0.16 rad behind the end's plan while the motor saturates (measured), then
    // catches up and comes to rest. Held to the plan within 0.25 rad; that it is not dropped
    // is the speed and rest checks.
    check_brought_to_rest(&s, "swing-up stopped at its fastest", HeldTo::Plan, 0.25);
}

/// An arm swinging freely through the bottom with its muscle empty (the bridge was inactive,
/// its valve vented): the planner brings it to rest from the state it measures. The muscle
/// must fill before its wire pulls (a third of a second from empty); the plan starts from the
/// negative torque state its pressure stands for (`measured_state`), and the arm follows the
/// reference within 0.05 rad.
#[test]
fn a_freely_swinging_arm_with_an_empty_muscle_is_brought_to_rest_on_its_reference() {
    let model = ModelParams::default();
    let phases = PhaseSettings::default();
    let config = SimConfig {
        initial_velocity: 3.3,
        ..SimConfig::default()
    };
    // Seen at t = 0, the stop's plan from t = LEAD: where the arm will be then.
    let measured = pe_hybrid::stopping::free_state_at(&model, (0.0, 3.3, 0.0, 0.0), 0.0, LEAD);
    assert!(measured[2] < -1.0, "an empty muscle's state: {measured}");
    let base = Preset::builtin("paper-deg").unwrap();
    let base_spec = base.to_spec(&Overrides::default()).unwrap();
    let stop_spec = stop_task(
        &[],
        LEAD,
        (measured, LEAD),
        &pe_hybrid::model::HybridDynamics::new(&model),
        base_spec.weights,
        base_spec.motor_limit,
        &phases,
    )
    .expect("a moving arm is brought to rest");
    let stop = plan(&model, &stop_spec, &base.solver, |_| {}).unwrap();
    let steps = (LEAD / model.dt).round() as usize + stop.solution.controls.len() + 250;
    let mut plant = SimPlant::new(&model, &config);
    let run = closed_loop::run_plans(
        &mut plant,
        &model,
        &[(0.0, stop.executable(1, LEAD))],
        PamPiGains::default(),
        MotorSettings::default(),
        steps,
    )
    .unwrap();
    let s = Stopped {
        run,
        stop,
        t_s: LEAD,
    };
    check_brought_to_rest(&s, "free swing, empty muscle", HeldTo::Reference, 0.05);
}
