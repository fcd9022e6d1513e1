//! How a node's heap gives memory back.
//!
//! glibc serves a request of 128 KiB or more with its own `mmap`, and unmaps it when freed,
//! but it then raises that threshold to the size just freed (up to 32 MiB). After the first
//! trajectory (280 KB) or DDS receive buffer (256 KiB) is freed, blocks of that size come from
//! the arenas instead, where freed space between live blocks stays mapped. A node that takes
//! a plan every 30 s then grows its RSS in steps at the plans, for as long as it runs
//! (measured across two hosts, 17 plans in 3 minutes: the recorder +2.4 MB; +1.4 MB with the
//! threshold fixed, most of that its `/diagnostics` history filling). Keeping the threshold
//! where glibc starts makes every large block a mapping of its own again, returned when freed.
//!
//! The cost is one `mmap`/`munmap` pair per large block: a few per plan, and one per 256 KiB
//! of received DDS traffic; the control loops allocate nothing that large per step.

/// Blocks of this size or more get a mapping of their own (glibc's initial threshold).
pub const LARGE_BLOCK_BYTES: usize = 128 * 1024;

/// Fixes glibc's `mmap` threshold at [`LARGE_BLOCK_BYTES`], unless the environment sets it
/// (`MALLOC_MMAP_THRESHOLD_`, or `glibc.malloc.mmap_threshold` in `GLIBC_TUNABLES`): a
/// threshold given there stands. An error says why it could not; other C libraries (musl)
/// always map large blocks and need nothing.
pub fn return_large_blocks() -> Result<(), String> {
    if threshold_set_by_environment(
        std::env::var("MALLOC_MMAP_THRESHOLD_").ok().as_deref(),
        std::env::var("GLIBC_TUNABLES").ok().as_deref(),
    ) {
        return Ok(());
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets an allocator tunable; called before any thread starts.
        let ok = unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, LARGE_BLOCK_BYTES as libc::c_int) };
        if ok != 1 {
            return Err(format!(
                "mallopt(M_MMAP_THRESHOLD, {LARGE_BLOCK_BYTES}) failed: large blocks may stay in the heap after they are freed"
            ));
        }
    }
    Ok(())
}

/// Bytes the allocator holds in mappings of their own (glibc's `mallinfo2().hblkhd`), for
/// the tests; 0 elsewhere.
pub fn mapped_block_bytes() -> usize {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallinfo2 only reads the allocator's counters.
        unsafe { libc::mallinfo2() }.hblkhd
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        0
    }
}

/// Does the environment (`MALLOC_MMAP_THRESHOLD_`, `GLIBC_TUNABLES`) set the threshold?
pub fn threshold_set_by_environment(env_threshold: Option<&str>, tunables: Option<&str>) -> bool {
    env_threshold.is_some_and(|v| !v.trim().is_empty())
        || tunables.is_some_and(|t| {
            t.split(':')
                .any(|kv| kv.trim_start().starts_with("glibc.malloc.mmap_threshold="))
        })
}

#[cfg(test)]
mod tests {
    use super::threshold_set_by_environment as set;

    #[test]
    fn a_threshold_from_the_environment_stands() {
        assert!(!set(None, None));
        assert!(!set(Some(" "), Some("glibc.malloc.arena_max=2")));
        assert!(set(Some("33554432"), None));
        assert!(set(
            None,
            Some("glibc.malloc.arena_max=2:glibc.malloc.mmap_threshold=65536")
        ));
        assert!(!set(None, Some("glibc.malloc.mmap_max=0")));
    }
}
