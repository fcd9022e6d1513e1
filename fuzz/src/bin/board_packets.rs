//! `pe_hybrid::fuzz_targets::board_packets` under AFL++ (tests/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| pe_hybrid::fuzz_targets::board_packets(data));
}
