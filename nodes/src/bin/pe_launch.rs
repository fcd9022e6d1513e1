//! `pe_launch`: brings the suite up without ROS 2.
//!
//! ```text
//! pe_launch launch_scripts/pe_arm.launch.yaml [name:=value ...]
//! ```
//! Starts every node of the launch file as its own process (executables beside this one),
//! passes their parameters, forwards their output prefixed by node name, and stops them all
//! cleanly on Ctrl-C or SIGTERM.

use pe_hybrid_nodes::launch::{supervisor, LaunchFile};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.is_empty() || args[0] == "--help" || args[0] == "-h" {
        eprintln!("usage: pe_launch LAUNCH_FILE [name:=value ...]");
        return ExitCode::from(if args.is_empty() { 2 } else { 0 });
    }
    let path = PathBuf::from(&args[0]);
    let mut overrides = BTreeMap::new();
    for a in &args[1..] {
        match a.split_once(":=") {
            Some((k, v)) => {
                overrides.insert(k.to_string(), v.to_string());
            }
            None => {
                eprintln!("error: launch argument `{a}`: expected name:=value");
                return ExitCode::from(2);
            }
        }
    }
    let lf = match LaunchFile::load(&path, &overrides) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let bin_dir = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("."));
    pe_hybrid_nodes::nodes::run_main(|| async move {
        let failures = supervisor::supervise(
            &bin_dir,
            &lf.nodes,
            pe_hybrid_nodes::nodes::shutdown_signal(),
            Duration::from_secs(5),
        )
        .await
        .map_err(pe_hybrid_nodes::nodes::NodeError::Runtime)?;
        if failures > 0 {
            return Err(pe_hybrid_nodes::nodes::NodeError::Runtime(format!(
                "{failures} node exit(s) with an error"
            )));
        }
        Ok(())
    })
}
