//! The recorder node (see `pe_hybrid_nodes::nodes::recorder`).
fn main() -> std::process::ExitCode {
    pe_hybrid_nodes::nodes::run_main(pe_hybrid_nodes::nodes::recorder::run)
}
