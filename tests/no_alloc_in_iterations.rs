//! `Solver::iterate` allocates nothing: every buffer is allocated in `Solver::new`.

use pe_hybrid::ilqg::Solver;
use pe_hybrid::model::ModelParams;
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::task::HybridProblem;
#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

#[test]
fn iterations_allocate_nothing() {
    for (preset, f) in [("paper-deg", Some(2.0)), ("paper-swing-up", None)] {
        let p = Preset::builtin(preset).unwrap();
        let spec = p
            .to_spec(&Overrides {
                frequency: f,
                ..Default::default()
            })
            .unwrap();
        let problem = HybridProblem::new(&ModelParams::default(), &spec);
        let mut solver = Solver::new(p.solver, &problem, &problem.initial_controls()).unwrap();
        let before = allocations();
        let mut iterations = 0;
        while solver.stop_reason().is_none() && iterations < 30 {
            solver.iterate(&problem);
            iterations += 1;
        }
        let after = allocations();
        assert!(iterations >= 3);
        assert_eq!(
            after - before,
            0,
            "{preset}: {} allocations in {iterations} iterations",
            after - before
        );
    }
}
