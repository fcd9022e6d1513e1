//! `pe_hybrid::fuzz_targets::model_file` under AFL++ (tests/fuzz.sh).
fn main() {
    afl::fuzz!(|data: &[u8]| pe_hybrid::fuzz_targets::model_file(data));
}
