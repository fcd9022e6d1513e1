//! The plant bridge node (see `pe_hybrid_nodes::nodes::plant_bridge`).
fn main() -> std::process::ExitCode {
    pe_hybrid_nodes::nodes::run_main(pe_hybrid_nodes::nodes::plant_bridge::run)
}
