//! Is a block a mapping of its own while it lives? (glibc's `mallinfo2().hblkhd`.)

use pe_hybrid_nodes::ros::heap::mapped_block_bytes;
use std::hint::black_box;

/// Bytes of one 2500-step `HybridTrajectory`, as the recorder gets it.
pub const TRAJECTORY_BYTES: usize = 280_108;

pub fn mapped_while_alive(bytes: usize) -> bool {
    let before = mapped_block_bytes();
    let mut v: Vec<u8> = Vec::with_capacity(bytes);
    v.push(1);
    let v = black_box(v);
    let mapped = mapped_block_bytes() >= before + bytes;
    drop(v);
    mapped
}
