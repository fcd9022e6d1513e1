//! `pe_launch`: brings the suite up without ROS 2's launch.
//!
//! ```text
//! pe_launch [--print] LAUNCH_FILE [name:=value ...]
//! pe_launch [--print] PACKAGE FILE_NAME [name:=value ...]   (as `ros2 launch`, through AMENT_PREFIX_PATH)
//! ```
//! Starts every node of the launch file as its own process (executables beside this one),
//! passes their parameters, forwards their output prefixed by node name, and stops them all
//! cleanly on Ctrl-C or SIGTERM. `--print` prints each node's command line and exits.

use pe_hybrid_nodes::launch::{ament, supervisor, LaunchFile};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// `pe_launch`'s arguments.
#[derive(clap::Parser, Debug)]
#[command(
    name = "pe_launch",
    about = "Brings the suite up without ROS 2's launch: every node of a launch file as its own process",
    override_usage = "pe_launch [--print] LAUNCH_FILE [name:=value ...]\n       pe_launch [--print] PACKAGE FILE_NAME [name:=value ...]"
)]
struct Cli {
    /// Print each node's command line and exit.
    #[arg(long)]
    print: bool,
    /// A launch file, or a package and the name of a launch file in its share directory
    /// (found through AMENT_PREFIX_PATH), then the launch arguments as name:=value.
    #[arg(required = true, num_args = 1.., value_name = "ARGS", allow_hyphen_values = true)]
    args: Vec<String>,
}

/// The launch file the arguments name, and the index of the first launch argument.
fn launch_path(args: &[String]) -> Result<(PathBuf, usize), String> {
    let first = PathBuf::from(&args[0]);
    let by_package =
        !first.exists() && !args[0].contains('/') && args.get(1).is_some_and(|a| !a.contains(":="));
    if !by_package {
        return Ok((first, 1));
    }
    let ament_path = std::env::var("AMENT_PREFIX_PATH").unwrap_or_default();
    let share = ament::package_share(&args[0], &ament_path)?;
    Ok((ament::find_in_share(&share, &args[1])?, 2))
}

fn main() -> ExitCode {
    let cli = match pe_hybrid_nodes::cli::parse::<Cli>(std::env::args_os()) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let (print, args) = (cli.print, cli.args);
    let (path, first_arg) = match launch_path(&args) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut overrides = BTreeMap::new();
    for a in &args[first_arg..] {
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
    if print {
        println!("# {}", path.display());
        for n in &lf.nodes {
            let mut line = vec![bin_dir.join(&n.exec).display().to_string()];
            line.extend(n.argv.iter().cloned());
            println!("{}", line.join(" "));
        }
        return ExitCode::SUCCESS;
    }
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
