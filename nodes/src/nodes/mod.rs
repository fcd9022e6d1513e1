//! The suite's nodes, each a thin adapter: parameters -> core -> messages.

pub mod bridge_status;
pub mod control_loop;
pub mod execution;
pub mod motor_stabilizer;
pub mod pam_converter;
pub mod planner;
pub mod plant_bridge;
pub mod player;
pub mod recorder;

/// Runs a node's `main`: a tokio runtime, one-line start-up errors, exit code 2 for bad
/// configuration and 1 for run-time failures.
pub fn run_main<F, Fut>(f: F) -> std::process::ExitCode
where
    F: FnOnce() -> Fut,
    Fut: std::future::Future<Output = Result<(), NodeError>>,
{
    // Before any thread starts: large blocks go back to the system when freed.
    if let Err(e) = crate::ros::heap::return_large_blocks() {
        eprintln!("warning: {e}");
    }
    // What rustdds and ros2-client log goes to stderr, not nowhere.
    let exe = std::env::args_os()
        .next()
        .and_then(|a| {
            std::path::Path::new(&a)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "node".into());
    if let Err(e) = crate::ros::dds_log::install(&exe) {
        eprintln!("warning: {e}; the DDS log stays at error");
    }
    // One thread: a node's work is a short reaction per message, and on a small machine the
    // hand-offs between worker threads cost more latency than they save (the planner's solver
    // runs on the blocking pool).
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return std::process::ExitCode::from(1);
        }
    };
    match rt.block_on(f()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(NodeError::Config(m)) => {
            eprintln!("error: {m}");
            std::process::ExitCode::from(2)
        }
        Err(NodeError::Runtime(m)) => {
            eprintln!("error: {m}");
            std::process::ExitCode::from(1)
        }
    }
}

/// Why a node stopped.
#[derive(Debug)]
pub enum NodeError {
    /// Bad arguments, parameters or environment (exit 2).
    Config(String),
    /// A failure while running (exit 1).
    Runtime(String),
}

/// Waits for SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut term = match signal(SignalKind::terminate()) {
            Ok(s) => s,
            Err(_) => return std::future::pending().await,
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
