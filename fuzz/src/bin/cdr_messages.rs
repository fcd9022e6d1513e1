//! `pe_hybrid_nodes::fuzz_targets::cdr_messages` under AFL++ (tests/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| pe_hybrid_nodes::fuzz_targets::cdr_messages(data));
}
