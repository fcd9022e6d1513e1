//! The fault `ros::heap::return_large_blocks` is for, as glibc behaves by default: once one
//! large block is freed, the next ones of that size come from the heap, where freed space
//! stays mapped. If this test fails, glibc changed and the fix may no longer be needed.

#[path = "common/heap_probe.rs"]
mod heap_probe;

use heap_probe::{mapped_while_alive, TRAJECTORY_BYTES};

#[test]
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn glibc_raises_its_mmap_threshold_after_a_large_block_is_freed() {
    assert!(
        mapped_while_alive(TRAJECTORY_BYTES),
        "the first {TRAJECTORY_BYTES}-byte block was not mapped"
    );
    assert!(
        !mapped_while_alive(TRAJECTORY_BYTES),
        "the second {TRAJECTORY_BYTES}-byte block was mapped: glibc no longer raises its threshold"
    );
}
