//! `pe_hybrid_nodes::fuzz_targets::bag_sqlite` under AFL++ (tests/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| pe_hybrid_nodes::fuzz_targets::bag_sqlite(data));
}
