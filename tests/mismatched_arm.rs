//! Executions on an arm that is not the model (docs/model.md §10, §12): the arm of
//! params/arms/mismatched.yaml (I +20 %, mu x2, mass +10 %, C +25 %, a PAM 15 % weaker, 5 mm
//! of laxity, a tendon spring), with sensor noise, driven by the PAM converter and the motor
//! stabilizer step for step as the nodes do. Each task is planned from the hanging arm with
//! its lead-in and controlled end, first on the nominal model, then on the model identified
//! from an excitation run of the same arm. The table goes to stdout (docs/mismatched-arm.md):
//! `cargo test --release --test mismatched_arm -- --nocapture`. The tracking bounds of
//! docs/mismatched-arm.md are asserted.

#[path = "common/arms.rs"]
mod arms;

use pe_hybrid::control::{closed_loop, MotorSettings, PamPiGains};
use pe_hybrid::identify::{identify, IdentifySettings};
use pe_hybrid::model::ModelParams;
use pe_hybrid::phases::PhaseSettings;
use pe_hybrid::plan::plan;
use pe_hybrid::plant::sim::NoiseConfig;
use pe_hybrid::plant::{SimConfig, SimPlant, TorquePulse};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::State;
use std::f64::consts::PI;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Task {
    Swing(f64),
    SwingUp,
}

/// One execution's figures. Tracking figures are over the task's steps (after the lead-in,
/// before the end).
#[derive(Debug, Clone, Copy)]
struct Row {
    rms: f64,
    max: f64,
    /// theta - theta_ref at the task's end [rad].
    final_error: f64,
    pam_share: f64,
    lead_in_peak: f64,
    end_peak: f64,
    /// From the task's end until the arm last moved faster than 0.05 rad/s [s].
    rest_after: f64,
    end_seconds: f64,
    /// In the 2 s after the plan: the largest speed, and how far the angle moved.
    after_speed: f64,
    after_drift: f64,
    /// A swing-up's largest distance from pi in the 2 s after the plan.
    hold_error: f64,
    /// After a push: the time from its start until the arm is back within 0.05 rad, and
    /// within 0.005 rad, of the reference for good (0: never left that band).
    recovery: Option<(f64, f64)>,
}

const AFTER: usize = 500;

fn execute(truth: &ModelParams, model: &ModelParams, task: Task, push: bool) -> Row {
    let (preset, frequency) = match task {
        Task::Swing(f) => ("paper-deg", Some(f)),
        Task::SwingUp => ("paper-swing-up", None),
    };
    let p = Preset::builtin(preset).unwrap();
    let spec = p
        .to_spec(&Overrides {
            frequency,
            ..Default::default()
        })
        .unwrap()
        .executed_from(State::zeros(), PhaseSettings::default());
    let planned = plan(model, &spec, &p.solver, |_| {}).unwrap();
    let span = planned.span;
    let dt = model.dt;
    let n = planned.solution.controls.len();
    let (ts, te) = (span.tracking_start, span.tracking_end);
    let pulse_k = ts + (te - ts) / 2;
    let pulse = if push {
        TorquePulse {
            start: pulse_k as f64 * dt,
            duration: 0.2,
            torque: 20.0,
        }
    } else {
        TorquePulse::default()
    };
    let config = SimConfig {
        noise: NoiseConfig {
            velocity_std: 0.01,
            pressure_std: 0.002,
            force_std: 2.0,
            seed: 7,
            ..Default::default()
        },
        pulse,
        ..Default::default()
    };
    let mut plant = SimPlant::new(truth, &config);
    let run = closed_loop::run(
        &mut plant,
        model,
        &planned.executable(1, 0.0),
        PamPiGains::default(),
        MotorSettings::default(),
        n + AFTER,
    )
    .unwrap();
    let reference = &planned.reference;
    let err = |k: usize| run[k].theta - reference[k].0;
    let task_steps = ts..te;
    let rms = (task_steps.clone().map(|k| err(k).powi(2)).sum::<f64>() / (te - ts) as f64).sqrt();
    let max = task_steps.clone().map(|k| err(k).abs()).fold(0.0, f64::max);
    let pam: f64 = task_steps.clone().map(|k| run[k].pam_torque.max(0.0)).sum();
    let motor: f64 = task_steps.clone().map(|k| run[k].motor_torque.abs()).sum();
    let peak = |r: std::ops::Range<usize>| r.map(|k| run[k].motor_torque.abs()).fold(0.0, f64::max);
    let last_moving = (te..n + AFTER)
        .rev()
        .find(|&k| run[k].theta_dot.abs() >= 0.05);
    let after = &run[n..];
    let back_within = |band: f64| {
        (pulse_k..te)
            .rev()
            .find(|&k| err(k).abs() >= band)
            .map_or(0.0, |k| (k + 1 - pulse_k) as f64 * dt)
    };
    let recovery = push.then(|| (back_within(0.05), back_within(0.005)));
    Row {
        rms,
        max,
        final_error: run[te].theta - reference[te].0,
        pam_share: pam / (pam + motor),
        lead_in_peak: peak(0..ts),
        end_peak: peak(te..n),
        rest_after: last_moving.map_or(0.0, |k| (k + 1 - te) as f64 * dt),
        end_seconds: (n - te) as f64 * dt,
        after_speed: after.iter().map(|s| s.theta_dot.abs()).fold(0.0, f64::max),
        after_drift: after
            .iter()
            .map(|s| (s.theta - run[n - 1].theta).abs())
            .fold(0.0, f64::max),
        hold_error: after
            .iter()
            .map(|s| (s.theta - PI).abs())
            .fold(0.0, f64::max),
        recovery,
    }
}

fn name(task: Task) -> String {
    match task {
        Task::Swing(f) => format!("swing {f} Hz"),
        Task::SwingUp => "swing-up".into(),
    }
}

#[test]
fn the_paper_tasks_on_an_arm_that_is_not_the_model_nominal_then_identified() {
    let nominal = ModelParams::default();
    let truth = arms::true_arm();
    let record = arms::excitation_run(&truth, &nominal, 21);
    let identified = identify(&record, &nominal, &IdentifySettings::default())
        .expect("identified")
        .model;
    let tasks = [
        Task::Swing(0.5),
        Task::Swing(2.0),
        Task::Swing(4.0),
        Task::SwingUp,
    ];
    println!(
        "| task | model | RMS [rad] | max [rad] | final error [rad] | PAM share | lead-in motor peak [N m] | end motor peak [N m] | at rest after the task [s] | after the plan: speed [rad/s], moved [rad] |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut rows = vec![];
    for (label, model) in [("nominal", &nominal), ("identified", &identified)] {
        for task in tasks {
            let r = execute(&truth, model, task, false);
            if task == Task::SwingUp {
                // Its cost is on the final state only: no reference to track on the way.
                println!(
                    "| {} | {label} | | | {:+.4} | {:.1} % | (none) | (none) | held by the LQR within {:.4} rad of pi for 2 s | |",
                    name(task),
                    r.final_error,
                    100.0 * r.pam_share,
                    r.hold_error
                );
            } else {
                println!(
                    "| {} | {label} | {:.4} | {:.4} | {:+.4} | {:.1} % | {:.1} | {:.1} | {:.2} of {:.2} | {:.3}, {:.4} |",
                    name(task),
                    r.rms,
                    r.max,
                    r.final_error,
                    100.0 * r.pam_share,
                    r.lead_in_peak,
                    r.end_peak,
                    r.rest_after,
                    r.end_seconds,
                    r.after_speed,
                    r.after_drift
                );
            }
            rows.push((label, task, r));
        }
    }
    for (label, task, r) in &rows {
        let what = format!("{} on the {label} model: {r:?}", name(*task));
        // Gentle outside the task, and no free swing after it.
        assert!(r.lead_in_peak <= 30.0 + 1e-9, "{what}");
        assert!(r.end_peak <= 30.0 + 1e-9, "{what}");
        match task {
            Task::Swing(_) => {
                assert!(
                    r.rest_after <= r.end_seconds,
                    "not at rest when the plan ended: {what}"
                );
                assert!(
                    r.after_speed < 0.05 && r.after_drift < 0.01,
                    "moved after the plan: {what}"
                );
            }
            Task::SwingUp => {
                assert!(r.final_error.abs() <= 0.059, "{what}");
                assert!(
                    r.hold_error <= 0.059,
                    "the LQR did not hold it at the top: {what}"
                );
            }
        }
    }
    // The aims at 2 Hz, with the identified model.
    let r = rows
        .iter()
        .find(|(l, t, _)| *l == "identified" && *t == Task::Swing(2.0))
        .unwrap()
        .2;
    assert!(r.max <= 0.1, "2 Hz, identified: max {} rad", r.max);
    assert!(r.rms <= 0.02, "2 Hz, identified: RMS {} rad", r.rms);
}

#[test]
fn a_push_in_the_middle_of_the_2_hz_swing_is_recovered() {
    let nominal = ModelParams::default();
    let truth = arms::true_arm();
    let quiet = execute(&truth, &nominal, Task::Swing(2.0), false);
    let pushed = execute(&truth, &nominal, Task::Swing(2.0), true);
    let (back, back_fine) = pushed.recovery.expect("a push was given");
    println!(
        "a 20 N m push for 0.2 s in the middle of the 2 Hz swing (nominal model): max error {:.4} rad (without it {:.4}); back within 0.05 rad after {back:.3} s (0: never left it), within 0.005 rad after {back_fine:.3} s",
        pushed.max, quiet.max
    );
    assert!(
        pushed.max > quiet.max + 0.005,
        "the push did nothing: {pushed:?}"
    );
    // The feedback holds it: a 20 N m push moves the arm by millimetres, and it is back
    // within 5 mrad of the reference within the push's second.
    assert!(
        back < 0.5 && back_fine > 0.0 && back_fine < 1.0,
        "{pushed:?}"
    );
    assert!(pushed.after_speed < 0.05, "{pushed:?}");
}
