//! Receding-horizon iLQG (docs/model.md §15) against the plan with its gains, in closed loop
//! step for step as the nodes run: on the arm that is not the model (params/arms/
//! mismatched.yaml), planned on the nominal model, with sensor noise and a 0.2 s, 20 N m push
//! in the middle of the task; and on the exact model. The table goes to stdout (docs/mpc.md):
//! `cargo test --release --test mpc_tracking -- --nocapture`.
//! Cycle times are reported, not asserted (the benchmark `mpc_cycle` measures them).

#[path = "common/arms.rs"]
mod arms;

use pe_hybrid::control::closed_loop::{self, LoopSample, MpcRunStats};
use pe_hybrid::control::{MotorSettings, PamPiGains};
use pe_hybrid::model::ModelParams;
use pe_hybrid::mpc::{Mpc, MpcSettings};
use pe_hybrid::phases::PhaseSettings;
use pe_hybrid::plan::{plan, Plan};
use pe_hybrid::plant::sim::NoiseConfig;
use pe_hybrid::plant::{SimConfig, SimPlant, TorquePulse};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::State;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Task {
    Swing(f64),
    SwingUp,
}

fn name(task: Task) -> String {
    match task {
        Task::Swing(f) => format!("swing {f} Hz"),
        Task::SwingUp => "swing-up".into(),
    }
}

fn planned(model: &ModelParams, task: Task) -> (Plan, Preset) {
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
    (plan(model, &spec, &p.solver, |_| {}).unwrap(), p)
}

/// Tracking figures over the task's steps.
#[derive(Debug, Clone, Copy)]
struct Row {
    rms: f64,
    max: f64,
    pam_share: f64,
}

/// What a run is scored against: a swing's reference, a swing-up's offline states (its
/// cost has no reference on the way).
fn target(planned: &Plan, task: Task, k: usize) -> f64 {
    match task {
        Task::Swing(_) => planned.reference[k].0,
        Task::SwingUp => planned.solution.states[k][0],
    }
}

fn score(planned: &Plan, task: Task, run: &[LoopSample]) -> Row {
    let (ts, te) = (planned.span.tracking_start, planned.span.tracking_end);
    let err = |k: usize| run[k].theta - target(planned, task, k);
    let rms = ((ts..te).map(|k| err(k).powi(2)).sum::<f64>() / (te - ts) as f64).sqrt();
    let max = (ts..te).map(|k| err(k).abs()).fold(0.0, f64::max);
    let pam: f64 = (ts..te).map(|k| run[k].pam_torque.max(0.0)).sum();
    let motor: f64 = (ts..te).map(|k| run[k].motor_torque.abs()).sum();
    Row {
        rms,
        max,
        pam_share: pam / (pam + motor),
    }
}

fn plant_config(planned: &Plan, push: bool, noise: bool) -> SimConfig {
    let (ts, te) = (planned.span.tracking_start, planned.span.tracking_end);
    SimConfig {
        noise: if noise {
            NoiseConfig {
                velocity_std: 0.01,
                pressure_std: 0.002,
                force_std: 2.0,
                seed: 7,
                ..Default::default()
            }
        } else {
            NoiseConfig::default()
        },
        pulse: if push {
            TorquePulse {
                start: (ts + (te - ts) / 2) as f64 * planned.dt,
                duration: 0.2,
                torque: 20.0,
            }
        } else {
            TorquePulse::default()
        },
        ..Default::default()
    }
}

const AFTER: usize = 250;

fn with_gains(
    truth: &ModelParams,
    model: &ModelParams,
    planned: &Plan,
    config: &SimConfig,
) -> Vec<LoopSample> {
    let mut plant = SimPlant::new(truth, config);
    let n = planned.solution.controls.len();
    closed_loop::run(
        &mut plant,
        model,
        &planned.executable(1, 0.0),
        PamPiGains::default(),
        MotorSettings::default(),
        n + AFTER,
    )
    .unwrap()
}

fn with_mpc(
    truth: &ModelParams,
    model: &ModelParams,
    planned: &Plan,
    preset: &Preset,
    config: &SimConfig,
    run_cycle: impl FnMut(usize) -> bool,
) -> (Vec<LoopSample>, MpcRunStats) {
    let mut plant = SimPlant::new(truth, config);
    let n = planned.solution.controls.len();
    let mut mpc = Mpc::new(
        model,
        planned,
        1,
        0.0,
        MpcSettings::default(),
        preset.solver,
    )
    .unwrap();
    closed_loop::run_mpc(
        &mut plant,
        model,
        planned.executable(1, 0.0),
        &mut mpc,
        PamPiGains::default(),
        MotorSettings::default(),
        n + AFTER,
        run_cycle,
    )
    .unwrap()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn mpc_against_the_plan_on_the_mismatched_arm_with_a_push_and_on_the_exact_model() {
    let nominal = ModelParams::default();
    let truth = arms::true_arm();
    let tasks = [
        Task::Swing(0.5),
        Task::Swing(2.0),
        Task::Swing(4.0),
        Task::SwingUp,
    ];
    println!("| task | arm | plan + gains: RMS [rad] | max [rad] | PAM share | MPC: RMS [rad] | max [rad] | PAM share | MPC cycle p50 / p99 / max [ms] | cycles over 4 ms |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut all_cycles = vec![];
    for task in tasks {
        let (planned, preset) = planned(&nominal, task);
        for (arm, truth, push, noise) in [
            ("mismatched, push", &truth, true, true),
            ("exact", &nominal, false, false),
        ] {
            let config = plant_config(&planned, push, noise);
            let plain = score(
                &planned,
                task,
                &with_gains(truth, &nominal, &planned, &config),
            );
            let (run, stats) = with_mpc(truth, &nominal, &planned, &preset, &config, |_| true);
            let mpc = score(&planned, task, &run);
            let mut cycles = stats.cycle_seconds.clone();
            cycles.sort_by(f64::total_cmp);
            let misses = cycles.iter().filter(|&&c| c > 0.004).count();
            println!(
                "| {} | {arm} | {:.4} | {:.4} | {:.1} % | {:.4} | {:.4} | {:.1} % | {:.3} / {:.3} / {:.3} | {misses} of {} |",
                name(task),
                plain.rms,
                plain.max,
                100.0 * plain.pam_share,
                mpc.rms,
                mpc.max,
                100.0 * mpc.pam_share,
                1e3 * percentile(&cycles, 0.5),
                1e3 * percentile(&cycles, 0.99),
                1e3 * cycles.last().unwrap(),
                cycles.len(),
            );
            // Every step of the execution had a policy to follow.
            let n = planned.solution.controls.len();
            assert!(
                stats.first_step_without_policy.is_none_or(|j| j >= n),
                "{}: no policy at step {:?} of {n}",
                name(task),
                stats.first_step_without_policy
            );
            assert!(stats.iterations.iter().all(|&i| (1..=2).contains(&i)));
            if arm == "exact" {
                assert!(
                    mpc.rms <= plain.rms * 1.01 + 1e-4,
                    "{} on the exact model: MPC RMS {} against the plan's {}",
                    name(task),
                    mpc.rms,
                    plain.rms
                );
            }
            all_cycles.extend(cycles);
        }
    }
    all_cycles.sort_by(f64::total_cmp);
    println!(
        "\nAll {} cycles (N = 250, 2 iterations, this test's thread beside the simulation): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        all_cycles.len(),
        1e3 * percentile(&all_cycles, 0.5),
        1e3 * percentile(&all_cycles, 0.99),
        1e3 * all_cycles.last().unwrap()
    );
}

#[test]
fn an_overrun_keeps_the_last_policy_and_the_plan_goes_on_once_the_policies_stop() {
    let model = ModelParams::default();
    let (planned, preset) = planned(&model, Task::Swing(2.0));
    let config = plant_config(&planned, false, false);
    // Cycles 1000..1100 overrun (100 steps, less than a horizon), then all from 1500 on: the
    // planner stopped (it died, or lost its joint states).
    let (gap, stop) = (1000..1100, 1500);
    let (run, stats) = with_mpc(&model, &model, &planned, &preset, &config, |j| {
        !gap.contains(&j) && j < stop
    });
    // Cycles are asked for until the task's end.
    let n = planned.solution.controls.len();
    assert_eq!(stats.skipped, gap.len() + (n - stop));
    // Through the short gap the arm kept tracking as well as anywhere else.
    let err = |k: usize| (run[k].theta - planned.reference[k].0).abs();
    let gap_max = gap.clone().map(err).fold(0.0, f64::max);
    let before_max = (500..1000).map(err).fold(0.0, f64::max);
    assert!(
        gap_max < 2.0 * before_max + 1e-3,
        "tracking in the gap {gap_max} rad, before it {before_max} rad"
    );
    // Once the last policy (planned at step 1499, 250 steps long) has run out, the plan
    // itself goes on: every step to its own end has a step to follow, through its
    // controlled end to the hanging arm at rest; only after that are the commands safe.
    assert_eq!(stats.first_step_without_policy, Some(n));
    assert_eq!(stats.steps_without_policy, run.len() - n);
    let after_policies = stop - 1 + MpcSettings::default().steps(model.dt);
    let worst = (after_policies..planned.span.tracking_end)
        .map(err)
        .fold(0.0, f64::max);
    assert!(
        worst < 0.05,
        "following the plan, {worst} rad off its reference"
    );
    let last = &run[n - 1];
    assert!(
        last.theta.abs() < 0.02 && last.theta_dot.abs() < 0.05,
        "the plan's end left the arm at {} rad, {} rad/s",
        last.theta,
        last.theta_dot
    );
    let safe_pressure = model.pam.regulator_min;
    for s in &run[n..] {
        assert_eq!(s.motor_torque, 0.0, "at {} s", s.t);
        assert_eq!(s.pressure_command, safe_pressure, "at {} s", s.t);
    }
}
