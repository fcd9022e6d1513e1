//! The paper's tasks solved the way `../shared/anchors/ilqg-c` measures its C99 iLQG: best of
//! `-r` full solves (default 20) from the trivial initial controls, each in a solver reset
//! in place (the C one's buffers are static), one line per task,
//! `task N iterations cost solve_ms us_per_iteration`. `launch_scripts/bench_vs_c.sh` runs this
//! and the C one alternately, in the same run on the same machine, and prints them side by
//! side. `cargo bench --bench anchor -- [-r reps]`.

use pe_hybrid::ilqg::{Problem, Solver};
use pe_hybrid::model::ModelParams;
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::task::HybridProblem;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let reps = args
        .iter()
        .position(|a| a == "-r")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(20usize);
    let cases = [
        ("swing@0.5", "paper-deg", Some(0.5), 2500usize),
        ("swing@2", "paper-deg", Some(2.0), 2500),
        ("swing@4", "paper-deg", Some(4.0), 2500),
        ("swing-up", "paper-swing-up", None, 1250),
        ("swing@0.5", "paper-deg", Some(0.5), 250),
        ("swing@2", "paper-deg", Some(2.0), 250),
        ("swing@4", "paper-deg", Some(4.0), 250),
    ];
    let model = ModelParams::default();
    for (name, preset, frequency, n) in cases {
        let p = Preset::builtin(preset).expect("shipped preset");
        let spec = p
            .to_spec(&Overrides {
                frequency,
                duration: Some(n as f64 * model.dt),
                ..Default::default()
            })
            .expect("valid overrides");
        let problem = HybridProblem::new(&model, &spec);
        assert_eq!(problem.horizon(), n);
        let mut best = f64::INFINITY;
        let mut result = (0, 0.0);
        let initial = problem.initial_controls();
        let mut s = Solver::new(p.solver, &problem, &initial).expect("solvable");
        for _ in 0..reps {
            let t0 = Instant::now();
            s.reset(&problem, &initial).expect("solvable");
            let sol = s.solve_in_place(&problem, |_| {});
            let dt = t0.elapsed().as_secs_f64();
            best = best.min(dt);
            result = sol;
        }
        println!(
            "{name} {n} {} {:.4} {:.4} {:.2}",
            result.0,
            result.1,
            best * 1e3,
            best * 1e6 / result.0 as f64
        );
    }
}
