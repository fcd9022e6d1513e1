//! `Solver::iterate` allocates nothing: every buffer is allocated in `Solver::new`.

use pe_hybrid::ilqg::Solver;
use pe_hybrid::model::ModelParams;
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::task::HybridProblem;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        let mut iterations = 0;
        while solver.stop_reason().is_none() && iterations < 30 {
            solver.iterate(&problem);
            iterations += 1;
        }
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert!(iterations >= 3);
        assert_eq!(
            after - before,
            0,
            "{preset}: {} allocations in {iterations} iterations",
            after - before
        );
    }
}
