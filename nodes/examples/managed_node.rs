//! A minimal managed (lifecycle) node: how a node puts `LifecycleServer` into its one
//! `select!` loop, and a stand-in for the plant bridge in tests/interop/lifecycle_peer.py.
//!
//! ```sh
//! cargo run -p pe_hybrid_nodes --example managed_node -- \
//!     --ros-args -r __node:=plant_bridge -p start:=inactive
//! ```
//!
//! Its callbacks: activate is refused while a fault is latched (`-p fault:=true` latches
//! one at start, `~/clear_fault` clears it); every other transition succeeds. With
//! `-p fault_after:=S` a fault latches S seconds after each activation and the node drops
//! itself to inactive. Only while active does it do its "work" (a counter).

use pe_hybrid::lifecycle::{CallbackResult, PrimaryState, Transition};
use pe_hybrid_nodes::nodes::{run_main, shutdown_signal, NodeError};
use pe_hybrid_nodes::ros::lifecycle::{LifecycleRequest, LifecycleServer};
use pe_hybrid_nodes::ros::params::NodeParams;
use pe_hybrid_nodes::ros::RosNode;
use serde::{Deserialize, Serialize};
use std::time::Duration;
use tokio::time::Instant;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ManagedParams {
    /// The state reached at start-up: unconfigured, inactive (configured) or active.
    start: String,
    /// A fault is latched at start.
    fault: bool,
    /// A fault latches this long after each activation [s]; 0: never.
    fault_after: f64,
}

impl Default for ManagedParams {
    fn default() -> Self {
        Self {
            start: "unconfigured".into(),
            fault: false,
            fault_after: 0.0,
        }
    }
}

impl NodeParams for ManagedParams {
    fn validate(&self) -> Result<(), String> {
        if !["unconfigured", "inactive", "active"].contains(&self.start.as_str()) {
            return Err(format!(
                "parameter `start` = {}: must be unconfigured, inactive or active",
                self.start
            ));
        }
        if !(self.fault_after.is_finite() && self.fault_after >= 0.0) {
            return Err(format!(
                "parameter `fault_after` = {} must be finite and >= 0",
                self.fault_after
            ));
        }
        Ok(())
    }
}

/// The node's transition callbacks.
fn on_transition(t: Transition, fault: bool) -> (CallbackResult, String) {
    match t {
        Transition::Activate if fault => (
            CallbackResult::Failure,
            "a fault is latched: call clear_fault first".into(),
        ),
        Transition::Activate => (CallbackResult::Success, "working".into()),
        _ => (CallbackResult::Success, String::new()),
    }
}

async fn run() -> Result<(), NodeError> {
    let mut rn =
        RosNode::<ManagedParams>::start("managed_node", "/pe_arm").map_err(NodeError::Config)?;
    let params = rn.params();
    let mut lifecycle = LifecycleServer::new(&mut rn).map_err(NodeError::Config)?;
    rn.spin().map_err(NodeError::Config)?;
    let mut fault = params.fault;
    let startup: &[Transition] = match params.start.as_str() {
        "inactive" => &[Transition::Configure],
        "active" => &[Transition::Configure, Transition::Activate],
        _ => &[],
    };
    for t in startup {
        if let Err(e) = lifecycle.local_transition(*t, |t| on_transition(t, fault)) {
            rn.logger.warn(&format!("start-up: {e}"));
        }
    }
    let mut fault_at = (lifecycle.is_active() && params.fault_after > 0.0)
        .then(|| Instant::now() + Duration::from_secs_f64(params.fault_after));
    let mut work: u64 = 0;
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = tick.tick() => {
                if lifecycle.is_active() {
                    work += 1;
                    if fault_at.is_some_and(|t| Instant::now() >= t) {
                        fault = true;
                        fault_at = None;
                        lifecycle.fail_from_active("fault_after elapsed");
                    }
                }
            }
            req = lifecycle.next() => match req {
                LifecycleRequest::ChangeState(change) => {
                    let now = lifecycle.complete(change, |t| on_transition(t, fault));
                    if now == PrimaryState::Active && params.fault_after > 0.0 {
                        fault_at = Some(Instant::now() + Duration::from_secs_f64(params.fault_after));
                    }
                }
                LifecycleRequest::ClearFault(call) => {
                    let answer = if std::mem::take(&mut fault) {
                        Ok("fault cleared: activate to resume".to_string())
                    } else {
                        Err("no fault is latched".to_string())
                    };
                    lifecycle.answer_clear_fault(call, answer);
                }
            },
        }
    }
    rn.logger.info(&format!(
        "shutting down in state {} after {work} ticks of work",
        lifecycle.state()
    ));
    Ok(())
}

fn main() -> std::process::ExitCode {
    run_main(run)
}
