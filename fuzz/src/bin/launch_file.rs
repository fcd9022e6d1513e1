//! `pe_hybrid_nodes::fuzz_targets::launch_file` under AFL++ (tests/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| pe_hybrid_nodes::fuzz_targets::launch_file(data));
}
