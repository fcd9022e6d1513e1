//! The motor_stabilizer node (see `pe_hybrid_nodes::nodes::motor_stabilizer`).
fn main() -> std::process::ExitCode {
    pe_hybrid_nodes::nodes::run_main(pe_hybrid_nodes::nodes::motor_stabilizer::run)
}
