//! Starts, watches and stops the node processes of a launch file.

use super::file::NodeSpec;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

fn spawn(bin_dir: &Path, spec: &NodeSpec) -> Result<Child, String> {
    let exe = bin_dir.join(&spec.exec);
    let mut child = Command::new(&exe)
        .args(&spec.argv)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    for (stream, is_err) in [
        (
            child
                .stdout
                .take()
                .map(|s| Box::new(s) as Box<dyn tokio::io::AsyncRead + Unpin + Send>),
            false,
        ),
        (
            child
                .stderr
                .take()
                .map(|s| Box::new(s) as Box<dyn tokio::io::AsyncRead + Unpin + Send>),
            true,
        ),
    ] {
        let Some(stream) = stream else { continue };
        let name = spec.name.clone();
        tokio::spawn(async move {
            let mut lines = BufReader::new(stream).lines();
            while let Ok(Some(line)) = lines.next_line().await {
                if is_err {
                    eprintln!("[{name}] {line}");
                } else {
                    println!("[{name}] {line}");
                }
            }
        });
    }
    Ok(child)
}

/// Sends the node SIGINT, as Ctrl-C in its terminal would (it then shuts down cleanly).
fn interrupt(child: &Child) {
    // A child not yet reaped has an id; one reaped has none and is not signalled, so the
    // id cannot name a recycled process.
    let Some(pid) = child.id().and_then(|p| libc::pid_t::try_from(p).ok()) else {
        return;
    };
    // SAFETY: kill(2) takes a pid and a signal number and touches no memory of ours.
    let _ = unsafe { libc::kill(pid, libc::SIGINT) };
}

/// Runs every node until `stop` resolves, restarting those marked `respawn`; then stops them
/// all (SIGINT, SIGKILL after `grace`). Returns how many exited with an error on their own.
pub async fn supervise(
    bin_dir: &Path,
    specs: &[NodeSpec],
    stop: impl std::future::Future<Output = ()>,
    grace: Duration,
) -> Result<usize, String> {
    let mut children: Vec<Option<Child>> = Vec::new();
    for s in specs {
        eprintln!("[pe_launch] starting {} ({})", s.name, s.exec);
        children.push(Some(spawn(bin_dir, s)?));
    }
    tokio::pin!(stop);
    let mut failures = 0;
    let mut poll = tokio::time::interval(Duration::from_millis(100));
    loop {
        tokio::select! {
            _ = &mut stop => break,
            _ = poll.tick() => {
                for (i, slot) in children.iter_mut().enumerate() {
                    let Some(child) = slot else { continue };
                    if let Ok(Some(status)) = child.try_wait() {
                        let spec = &specs[i];
                        eprintln!("[pe_launch] {} exited: {status}", spec.name);
                        if !status.success() {
                            failures += 1;
                        }
                        *slot = None;
                        if spec.respawn {
                            tokio::time::sleep(Duration::from_millis(500)).await;
                            eprintln!("[pe_launch] restarting {}", spec.name);
                            *slot = Some(spawn(bin_dir, spec)?);
                        }
                    }
                }
                if children.iter().all(Option::is_none) {
                    eprintln!("[pe_launch] every node has exited");
                    return Ok(failures);
                }
            }
        }
    }
    eprintln!(
        "[pe_launch] stopping {} node(s)",
        children.iter().flatten().count()
    );
    for child in children.iter().flatten() {
        interrupt(child);
    }
    let deadline = tokio::time::Instant::now() + grace;
    for (i, slot) in children.iter_mut().enumerate() {
        let Some(child) = slot else { continue };
        match tokio::time::timeout_at(deadline, child.wait()).await {
            Ok(Ok(status)) => eprintln!("[pe_launch] {} stopped: {status}", specs[i].name),
            _ => {
                eprintln!(
                    "[pe_launch] {} did not stop in {grace:?}: killing it",
                    specs[i].name
                );
                let _ = child.kill().await;
            }
        }
    }
    Ok(failures)
}
