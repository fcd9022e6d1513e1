//! The pam_converter node (see `pe_hybrid_nodes::nodes::pam_converter`).
fn main() -> std::process::ExitCode {
    pe_hybrid_nodes::nodes::run_main(pe_hybrid_nodes::nodes::pam_converter::run)
}
