//! Criterion benchmarks of the hot paths: one backward pass, one rollout, one iLQG
//! iteration, and full solves of the paper's tasks by horizon length.
//!
//! `cargo bench --bench ilqg`. Full solves report their throughput in iterations per second
//! (criterion's "elem/s"), so the time per iteration is its inverse.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use pe_hybrid::ilqg::backward::backward_pass;
use pe_hybrid::ilqg::rollout::rollout_with_law;
use pe_hybrid::ilqg::{Problem, Settings, Solver};
use pe_hybrid::model::ModelParams;
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::task::HybridProblem;
use std::hint::black_box;
use std::time::Duration;

fn problem(
    preset: &str,
    frequency: Option<f64>,
    duration: Option<f64>,
) -> (HybridProblem, Settings) {
    let p = Preset::builtin(preset).unwrap();
    let spec = p
        .to_spec(&Overrides {
            frequency,
            duration,
            ..Default::default()
        })
        .unwrap();
    (HybridProblem::new(&ModelParams::default(), &spec), p.solver)
}

fn passes(c: &mut Criterion) {
    let mut g = c.benchmark_group("pass");
    g.measurement_time(Duration::from_secs(3));
    for (n, duration) in [(1250usize, 5.0), (2500, 10.0)] {
        let (p, settings) = problem("paper-deg", Some(2.0), Some(duration));
        // A converged nominal trajectory and its law, as in the last iterations.
        let mut s = Solver::new(settings, &p, &p.initial_controls()).unwrap();
        let sol = s.solve(&p, |_| {});
        let mut kff = vec![nalgebra::Vector2::zeros(); n];
        let mut gains = sol.gains.clone();
        g.bench_with_input(BenchmarkId::new("backward", n), &n, |b, _| {
            b.iter(|| {
                black_box(
                    backward_pass(
                        &p,
                        &settings,
                        0.0,
                        &sol.states,
                        &sol.controls,
                        &mut kff,
                        &mut gains,
                    )
                    .unwrap(),
                )
            })
        });
        let mut x = sol.states.clone();
        let mut u = sol.controls.clone();
        g.bench_with_input(BenchmarkId::new("rollout", n), &n, |b, _| {
            b.iter(|| {
                black_box(rollout_with_law(
                    &p,
                    1.0,
                    &sol.states,
                    &sol.controls,
                    &kff,
                    &gains,
                    &mut x,
                    &mut u,
                ))
            })
        });
    }
    g.finish();
}

fn iteration(c: &mut Criterion) {
    let mut g = c.benchmark_group("iteration");
    g.measurement_time(Duration::from_secs(3));
    for (n, duration) in [(250usize, 1.0), (1250, 5.0), (2500, 10.0)] {
        let (p, settings) = problem("paper-deg", Some(2.0), Some(duration));
        // The second iteration of the 2 Hz swing (the first starts from the trivial guess).
        let mut s = Solver::new(settings, &p, &p.initial_controls()).unwrap();
        s.iterate(&p);
        g.bench_with_input(BenchmarkId::new("swing_2hz", n), &n, |b, _| {
            b.iter_batched(
                || s.clone(),
                |mut s| black_box(s.iterate(&p)),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

fn solves(c: &mut Criterion) {
    let mut g = c.benchmark_group("solve");
    g.measurement_time(Duration::from_secs(4)).sample_size(30);
    let cases = [
        ("swing_2hz", "paper-deg", Some(2.0), Some(5.0)),
        ("swing_2hz", "paper-deg", Some(2.0), None),
        ("swing_0.5hz", "paper-deg", Some(0.5), None),
        ("swing_4hz", "paper-deg", Some(4.0), None),
        ("swing_up", "paper-swing-up", None, None),
    ];
    for (name, preset, f, duration) in cases {
        let (p, settings) = problem(preset, f, duration);
        let n = p.horizon();
        let iterations = {
            let mut s = Solver::new(settings, &p, &p.initial_controls()).unwrap();
            s.solve(&p, |_| {}).iterations
        };
        g.throughput(Throughput::Elements(iterations as u64));
        g.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
            b.iter(|| {
                let mut s = Solver::new(settings, &p, &p.initial_controls()).unwrap();
                black_box(s.solve(&p, |_| {}).cost)
            })
        });
    }
    g.finish();
}

/// One receding-horizon cycle as the planner runs it at 250 Hz: shift the last policy one
/// step, re-roll it from a measured state off the plan, two iterations, fresh gains (N = 250).
fn mpc_cycle(c: &mut Criterion) {
    use pe_hybrid::mpc::{Mpc, MpcSettings};
    use pe_hybrid::phases::PhaseSettings;
    let mut g = c.benchmark_group("mpc");
    g.measurement_time(Duration::from_secs(3));
    let model = ModelParams::default();
    for (name, preset, frequency) in [
        ("swing_2hz", "paper-deg", Some(2.0)),
        ("swing_up", "paper-swing-up", None),
    ] {
        let p = Preset::builtin(preset).unwrap();
        let spec = p
            .to_spec(&Overrides {
                frequency,
                ..Default::default()
            })
            .unwrap()
            .executed_from(pe_hybrid::State::zeros(), PhaseSettings::default());
        let planned = pe_hybrid::plan::plan(&model, &spec, &p.solver, |_| {}).unwrap();
        let mut mpc = Mpc::new(&model, &planned, 1, 0.0, MpcSettings::default(), p.solver).unwrap();
        let n = planned.solution.controls.len();
        let mut k = 0usize;
        g.bench_function(BenchmarkId::new("cycle", name), |b| {
            b.iter(|| {
                // Walk along the task, a state 0.01 rad and 0.05 rad/s off the plan each
                // cycle; at its end start over (one rebuild in n cycles).
                k = if k + 1 >= n { 0 } else { k + 1 };
                if k == 0 {
                    mpc = Mpc::new(&model, &planned, 1, 0.0, MpcSettings::default(), p.solver)
                        .unwrap();
                }
                let mut x = planned.solution.states[k];
                x[0] += 0.01;
                x[1] -= 0.05;
                black_box(mpc.cycle(k as f64 * model.dt, x).unwrap())
            })
        });
    }
    g.finish();
}

criterion_group!(benches, passes, iteration, solves, mpc_cycle);
criterion_main!(benches);
