//! Simulation in the loop without middleware: the simulated plant, the PAM converter and the
//! motor stabilizer follow the planner's trajectories step for step, as the nodes do.

use pe_hybrid::control::{closed_loop, MotorSettings, PamPiGains};
use pe_hybrid::model::{ModelParams, PamMap};
use pe_hybrid::plan::{plan, Plan};
use pe_hybrid::plant::{SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::State;

fn solve(preset: &str, frequency: Option<f64>, x0: Option<State>) -> (Plan, f64) {
    let model = ModelParams::default();
    let p = Preset::builtin(preset).unwrap();
    let mut spec = p
        .to_spec(&Overrides {
            frequency,
            ..Default::default()
        })
        .unwrap();
    spec.initial_state = x0;
    (
        plan(&model, &spec, &p.solver, |_| {}).unwrap(),
        spec.motor_limit,
    )
}

/// Runs the plan from its own initial state (the PAM pressurised to hold its torque) for its
/// length plus `extra` steps; returns (RMS to the reference, RMS to the plan, trace).
fn run(p: &Plan, motor_limit: f64, extra: usize) -> (f64, f64, Vec<closed_loop::LoopSample>) {
    let model = ModelParams::default();
    let n = p.solution.controls.len();
    let x0 = p.solution.states[0];
    let traj = p.executable(1, 0.0);
    let hold = PamMap::new(&model.pam).pressure_for_torque(x0[2], x0[0]);
    let cfg = SimConfig {
        initial_angle: x0[0],
        initial_velocity: x0[1],
        initial_pressure: if x0[2] > 0.0 { hold.value } else { 0.0 },
        motor_limit,
        ..Default::default()
    };
    let mut plant = SimPlant::new(&model, &cfg);
    let motor = MotorSettings {
        motor_limit,
        ..Default::default()
    };
    let trace = closed_loop::run(
        &mut plant,
        &model,
        &traj,
        PamPiGains::default(),
        motor,
        n + extra,
    )
    .unwrap();
    let rms = |f: &dyn Fn(usize) -> f64| {
        ((0..n).map(|k| (trace[k].theta - f(k)).powi(2)).sum::<f64>() / n as f64).sqrt()
    };
    (
        rms(&|k| p.reference[k].0),
        rms(&|k| traj.states[k][0]),
        trace,
    )
}

#[test]
fn swings_follow_their_plans_closely() {
    for (f, max_dev) in [(0.5, 0.005), (2.0, 0.005), (4.0, 0.015)] {
        let (p, limit) = solve("paper-deg", Some(f), None);
        let (to_ref, to_plan, trace) = run(&p, limit, 0);
        assert!(to_plan < max_dev, "{f} Hz: {to_plan} rad from the plan");
        assert!(to_ref < 0.03, "{f} Hz: {to_ref} rad from the reference");
        assert!(trace
            .iter()
            .all(|s| (0.0..=0.6).contains(&s.pressure_command)));
        assert!(trace.iter().all(|s| s.motor_torque.abs() <= limit));
    }
}

#[test]
fn swing_from_hanging_tracks_under_five_hundredths() {
    let (p, limit) = solve("paper-deg", Some(2.0), Some(State::zeros()));
    let (to_ref, to_plan, _) = run(&p, limit, 0);
    assert!(to_plan < 0.005, "{to_plan}");
    assert!(to_ref < 0.05, "{to_ref}");
}

#[test]
fn swing_up_reaches_the_top_and_the_lqr_holds_it() {
    let (p, limit) = solve("paper-swing-up", None, None);
    let n = p.solution.controls.len();
    let (_, to_plan, trace) = run(&p, limit, 500);
    assert!(to_plan < 0.05, "{to_plan} rad from the plan");
    let end = trace[n - 1];
    assert!((end.theta - std::f64::consts::PI).abs() < 0.06, "{end:?}");
    // 2 s after the plan, the LQR (within the 10 N m motor limit) still holds it up.
    for s in &trace[n..] {
        assert!((s.theta - std::f64::consts::PI).abs() < 0.06, "{s:?}");
        assert!(s.motor_torque.abs() <= 10.0);
    }
}
