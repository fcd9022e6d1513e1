//! The fuzzers' inputs replayed on the stable toolchain, with no fuzzer: every file of
//! `fuzz/corpus/<target>/` (the seeds) and `fuzz/regressions/<target>/` (each input a fuzzer
//! found to crash, hang or exhaust memory, kept once fixed) through its target. A target
//! panics where its parser broke its contract, so each file here is a test. As under the
//! fuzzer's memory limit, an allocation sized by the input fails here: the test binary's
//! allocator refuses any single request over [`MAX_ALLOCATION`] (the process then aborts with
//! `memory allocation of N bytes failed`, after naming the input).

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The largest single allocation an input may cause (the inputs are a few kilobytes).
const MAX_ALLOCATION: usize = 256 << 20;

/// The input being replayed, for the message of a refused allocation (a fixed buffer: the
/// allocator must not allocate).
static CURRENT: [AtomicU64; 64] = [const { AtomicU64::new(0) }; 64];

struct Capped;

// SAFETY: forwards to the system allocator, or returns null (a failed allocation).
unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > MAX_ALLOCATION {
            refused(layout.size());
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > MAX_ALLOCATION {
            refused(new_size);
            return std::ptr::null_mut();
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Capped = Capped;

fn set_current(name: &str) {
    let bytes = &name.as_bytes()[..name.len().min((CURRENT.len() - 1) * 8)];
    for (i, word) in CURRENT[1..].iter().enumerate() {
        let mut w = [0u8; 8];
        for (k, b) in w.iter_mut().enumerate() {
            *b = bytes.get(i * 8 + k).copied().unwrap_or(0);
        }
        word.store(u64::from_le_bytes(w), Ordering::Relaxed);
    }
    CURRENT[0].store(bytes.len() as u64, Ordering::Relaxed);
}

fn refused(size: usize) {
    let mut name = [0u8; 63 * 8];
    for (i, word) in CURRENT[1..].iter().enumerate() {
        name[i * 8..i * 8 + 8].copy_from_slice(&word.load(Ordering::Relaxed).to_le_bytes());
    }
    let n = (CURRENT[0].load(Ordering::Relaxed) as usize).min(name.len());
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    let mut v = size;
    loop {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(b"fuzz_corpus: ");
    let _ = err.write_all(&name[..n]);
    let _ = err.write_all(b" asked for ");
    let _ = err.write_all(&digits[i..]);
    let _ = err.write_all(b" bytes at once: an allocation sized by the input\n");
}

type Target = fn(&[u8]);

const TARGETS: &[(&str, Target)] = &[
    ("board_packets", pe_hybrid::fuzz_targets::board_packets),
    ("model_file", pe_hybrid::fuzz_targets::model_file),
    ("cdr_messages", pe_hybrid_nodes::fuzz_targets::cdr_messages),
    ("launch_file", pe_hybrid_nodes::fuzz_targets::launch_file),
    ("ros_params", pe_hybrid_nodes::fuzz_targets::ros_params),
    ("bag_mcap", pe_hybrid_nodes::fuzz_targets::bag_mcap),
    ("bag_sqlite", pe_hybrid_nodes::fuzz_targets::bag_sqlite),
];

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return vec![];
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

#[test]
fn every_corpus_and_regression_input_passes_its_target() {
    let mut failed = Vec::new();
    for (name, target) in TARGETS {
        let seeds = files(&fuzz_dir().join("corpus").join(name));
        assert!(
            seeds.len() >= 2,
            "fuzz/corpus/{name} has {} seed(s): a target needs a corpus",
            seeds.len()
        );
        let regressions = files(&fuzz_dir().join("regressions").join(name));
        for file in seeds.iter().chain(&regressions) {
            let data = std::fs::read(file).unwrap();
            set_current(&format!(
                "{name}/{}",
                file.file_name().unwrap().to_string_lossy()
            ));
            if std::panic::catch_unwind(|| target(&data)).is_err() {
                failed.push(file.display().to_string());
            }
        }
    }
    assert!(
        failed.is_empty(),
        "inputs that fail their target: {failed:?}"
    );
}

#[test]
fn the_fuzz_crate_has_a_binary_for_every_target() {
    for (name, _) in TARGETS {
        let bin = fuzz_dir().join("src/bin").join(format!("{name}.rs"));
        let text =
            std::fs::read_to_string(&bin).unwrap_or_else(|e| panic!("{}: {e}", bin.display()));
        assert!(
            text.contains(&format!("fuzz_targets::{name}(")),
            "{}",
            bin.display()
        );
    }
}
