//! The benches that start DDS participants run inside a loopback-only network namespace:
//! this re-runs the bench there (once), and reads its one argument, the run's length.

use std::process::Command;

/// The run's length [s] from the command line (`default` if none), after re-running this
/// process inside a private network namespace with only `lo` when not in one yet. Needs
/// root or unprivileged user namespaces.
pub fn seconds_in_loopback_netns(default: f64) -> f64 {
    let seconds: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(default);
    if std::env::var_os("PE_HYBRID_NETNS").is_none() {
        let me = std::env::current_exe().expect("own path");
        let status = Command::new("unshare")
            .args([
                "--net",
                "--map-root-user",
                "--",
                "sh",
                "-c",
                "ip link set lo up && exec \"$0\" \"$@\"",
            ])
            .arg(&me)
            .arg(seconds.to_string())
            .env("PE_HYBRID_NETNS", "1")
            .status()
            .expect("unshare runs");
        std::process::exit(status.code().unwrap_or(1));
    }
    seconds
}
