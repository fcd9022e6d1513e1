//! The planner node (see `pe_hybrid_nodes::nodes::planner`).
fn main() -> std::process::ExitCode {
    pe_hybrid_nodes::nodes::run_main(pe_hybrid_nodes::nodes::planner::run)
}
