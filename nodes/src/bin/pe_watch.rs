//! `pe_watch`: prints every change of a node's status on `/diagnostics` as one JSON line
//! (`{"t": plant time, "name": node, "level": 0..3, "message": ...}`), for scripts and tests.
//!
//! ```text
//! pe_watch [--seconds S] [--ros-args ...]
//! ```

use futures::StreamExt;
use pe_hybrid_msgs::DiagnosticArray;
use pe_hybrid_nodes::nodes::{run_main, NodeError};
use pe_hybrid_nodes::ros::args::RosArgs;
use pe_hybrid_nodes::ros::params::NoParams;
use pe_hybrid_nodes::ros::time::to_seconds;
use pe_hybrid_nodes::ros::{qos, RosNode};
use std::collections::HashMap;
use std::io::Write;
use std::time::Duration;

fn main() -> std::process::ExitCode {
    let (own, ros) = RosArgs::split(std::env::args().skip(1).collect());
    let seconds = match own.as_slice() {
        [] => f64::INFINITY,
        [h] if h == "--help" || h == "-h" => {
            println!("usage: pe_watch [--seconds S] [--ros-args ...]\n\nPrints every change of a node's status on /diagnostics as one JSON line, for S seconds or until Ctrl-C.");
            return std::process::ExitCode::SUCCESS;
        }
        [flag, v] if flag == "--seconds" => match v.parse::<f64>() {
            Ok(s) if s > 0.0 => s,
            _ => {
                eprintln!("error: --seconds {v}: expected a number > 0");
                return std::process::ExitCode::from(2);
            }
        },
        other => {
            eprintln!("error: unexpected arguments {other:?}; usage: pe_watch [--seconds S] [--ros-args ...]");
            return std::process::ExitCode::from(2);
        }
    };
    let ros = match ros {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    run_main(move || async move {
        let mut rn =
            RosNode::<NoParams>::start_with("pe_watch", "/", &ros).map_err(NodeError::Config)?;
        let sub = rn
            .subscription::<DiagnosticArray>("/diagnostics", qos::reliable(10))
            .map_err(NodeError::Config)?;
        rn.spin().map_err(NodeError::Config)?;
        let mut stream = Box::pin(sub.async_stream());
        let mut last: HashMap<String, (u8, String)> = HashMap::new();
        let until = tokio::time::sleep(Duration::from_secs_f64(seconds.min(1e9)));
        tokio::pin!(until);
        let stop = pe_hybrid_nodes::nodes::shutdown_signal();
        tokio::pin!(stop);
        loop {
            tokio::select! {
                _ = &mut until => break,
                _ = &mut stop => break,
                Some(Ok((m, _))) = stream.next() => {
                    for s in m.status {
                        let key = (s.level, s.message.clone());
                        if last.get(&s.name) != Some(&key) {
                            let line = serde_json::json!({"t": to_seconds(&m.header.stamp), "name": s.name, "level": s.level, "message": s.message});
                            println!("{line}");
                            let _ = std::io::stdout().flush();
                            last.insert(s.name, key);
                        }
                    }
                }
            }
        }
        Ok(())
    })
}
