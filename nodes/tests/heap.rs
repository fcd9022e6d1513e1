//! What `ros::heap::return_large_blocks` (called first thing by every node's `main`) does:
//! trajectory-sized blocks stay mappings of their own, given back when freed, however many
//! were freed before. Its own binary, one test: the allocator's counters are per process.
//! `heap_glibc_default.rs` shows the fault without it.

#[path = "common/heap_probe.rs"]
mod heap_probe;

use heap_probe::{mapped_while_alive, TRAJECTORY_BYTES};
use pe_hybrid_nodes::ros::heap::{mapped_block_bytes, return_large_blocks, LARGE_BLOCK_BYTES};

#[test]
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn large_blocks_stay_mappings_of_their_own_after_one_is_freed() {
    return_large_blocks().expect("mallopt");
    for i in 0..5 {
        assert!(
            mapped_while_alive(TRAJECTORY_BYTES),
            "block {i} of {TRAJECTORY_BYTES} bytes came from the heap"
        );
    }
    assert!(mapped_while_alive(LARGE_BLOCK_BYTES + 4096));
    let before = mapped_block_bytes();
    assert!(
        !mapped_while_alive(LARGE_BLOCK_BYTES / 2),
        "small blocks stay in the heap"
    );
    assert_eq!(mapped_block_bytes(), before, "a block was not given back");
}
