//! A global allocator that counts allocations (and reallocations), for the tests that prove
//! a hot path allocates nothing. Include with `#[path = "common/counting_alloc.rs"] mod ...;`.
//!
//! The count is the calling thread's: the test harness's own threads (its main thread, the
//! output capture) allocate when they like, and on a loaded machine that would land inside
//! a measured span now and then.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

pub struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: a thread being torn down has no counter left, and allocates still.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations so far on this thread.
pub fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}
