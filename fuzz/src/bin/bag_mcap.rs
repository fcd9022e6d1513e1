//! `pe_hybrid_nodes::fuzz_targets::bag_mcap` under AFL++ (tests/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| pe_hybrid_nodes::fuzz_targets::bag_mcap(data));
}
