//! `pe_lifecycle`: what `ros2 lifecycle get/set/list` do, for a managed node of the suite
//! (the plant bridge), without a ROS 2 installation; and `clear-fault` for its latched
//! faults.
//!
//!   pe_lifecycle get                       the bridge's state
//!   pe_lifecycle set activate              a transition, by label or id
//!   pe_lifecycle list                      the transitions available now
//!   pe_lifecycle clear-fault               clear a latched fault (the cause must be gone)
//!   pe_lifecycle wait active               until the bridge is active (or --timeout)
//!   pe_lifecycle --node /pe_arm/plant_bridge --json ... [--ros-args ...]

use clap::{Parser, Subcommand};
use pe_hybrid_msgs::lifecycle::{self as msg, Transition};
use pe_hybrid_msgs::{trigger_service_type, TriggerRequest, TriggerResponse};
use pe_hybrid_nodes::nodes::{run_main, NodeError};
use pe_hybrid_nodes::ros::args::RosArgs;
use pe_hybrid_nodes::ros::params::NoParams;
use pe_hybrid_nodes::ros::RosNode;
use ros2_client::{Client, Message};
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(
    name = "pe_lifecycle",
    about = "Get and change the lifecycle state of a managed pe_hybrid node (the plant bridge)"
)]
struct Cli {
    #[command(subcommand)]
    what: What,
    /// The managed node.
    #[arg(long, global = true, default_value = "/pe_arm/plant_bridge")]
    node: String,
    /// Print the result as one JSON object.
    #[arg(long, global = true)]
    json: bool,
    /// Give up after this long [s].
    #[arg(long, global = true, default_value_t = 20.0)]
    timeout: f64,
}

#[derive(Subcommand, Debug)]
enum What {
    /// The current state.
    Get,
    /// Request a transition: configure, cleanup, activate, deactivate, shutdown (or an id).
    Set { transition: String },
    /// The transitions available now.
    List,
    /// Clear a latched fault (refused while its cause persists); then `set activate`.
    ClearFault,
    /// Wait until the node is in this state (a label: unconfigured, inactive, active, ...).
    Wait { state: String },
}

/// Sends `q` until a reply comes (only for idempotent calls) or the deadline passes.
async fn call_idempotent<Q: Message + Clone + 'static, A: Message + 'static>(
    c: &Client<Q, A>,
    q: Q,
    deadline: tokio::time::Instant,
) -> Result<A, NodeError> {
    loop {
        let id = c
            .async_send_request(q.clone())
            .await
            .map_err(|e| NodeError::Runtime(format!("send request: {e:?}")))?;
        match tokio::time::timeout(Duration::from_secs(1), c.async_receive_response(id)).await {
            Ok(Ok(a)) => return Ok(a),
            Ok(Err(e)) => return Err(NodeError::Runtime(format!("reply: {e:?}"))),
            Err(_) if tokio::time::Instant::now() < deadline => continue,
            Err(_) => return Err(NodeError::Runtime("timed out waiting for a reply".into())),
        }
    }
}

/// Sends `q` once and waits for its reply (a transition must not be sent twice).
async fn call_once<Q: Message + Clone + 'static, A: Message + 'static>(
    c: &Client<Q, A>,
    q: Q,
    deadline: tokio::time::Instant,
) -> Result<A, NodeError> {
    let id = c
        .async_send_request(q)
        .await
        .map_err(|e| NodeError::Runtime(format!("send request: {e:?}")))?;
    match tokio::time::timeout_at(deadline, c.async_receive_response(id)).await {
        Ok(Ok(a)) => Ok(a),
        Ok(Err(e)) => Err(NodeError::Runtime(format!("reply: {e:?}"))),
        Err(_) => Err(NodeError::Runtime(
            "timed out waiting for the reply (the transition may still have happened: check with `get`)".into(),
        )),
    }
}

/// A transition by label or id, as `ros2 lifecycle set` takes it.
fn transition(word: &str) -> Result<Transition, NodeError> {
    let labels = [
        ("configure", Transition::TRANSITION_CONFIGURE),
        ("cleanup", Transition::TRANSITION_CLEANUP),
        ("activate", Transition::TRANSITION_ACTIVATE),
        ("deactivate", Transition::TRANSITION_DEACTIVATE),
        ("shutdown", 0),
    ];
    if let Ok(id) = word.parse::<u8>() {
        return Ok(Transition {
            id,
            label: String::new(),
        });
    }
    labels
        .iter()
        .find(|(l, _)| *l == word)
        .map(|(l, id)| Transition {
            // By label (id 0): the node picks the shutdown that its state offers.
            id: if *l == "shutdown" { 0 } else { *id },
            label: l.to_string(),
        })
        .ok_or_else(|| {
            NodeError::Config(format!(
                "unknown transition `{word}`: use configure, cleanup, activate, deactivate, shutdown or an id"
            ))
        })
}

async fn run(cli: Cli, args: RosArgs) -> Result<serde_json::Value, NodeError> {
    let mut rn =
        RosNode::<NoParams>::start_with("pe_lifecycle", "/", &args).map_err(NodeError::Config)?;
    let cfg = NodeError::Config;
    let node = cli.node.trim_end_matches('/').to_string();
    let get = rn
        .client::<msg::GetStateRequest, msg::GetStateResponse>(
            &format!("{node}/get_state"),
            &msg::service_type("GetState"),
        )
        .map_err(cfg)?;
    let change = rn
        .client::<msg::ChangeStateRequest, msg::ChangeStateResponse>(
            &format!("{node}/change_state"),
            &msg::service_type("ChangeState"),
        )
        .map_err(cfg)?;
    let list = rn
        .client::<msg::GetAvailableTransitionsRequest, msg::GetAvailableTransitionsResponse>(
            &format!("{node}/get_available_transitions"),
            &msg::service_type("GetAvailableTransitions"),
        )
        .map_err(cfg)?;
    let clear = rn
        .client::<TriggerRequest, TriggerResponse>(
            &format!("{node}/clear_fault"),
            &trigger_service_type(),
        )
        .map_err(cfg)?;
    rn.spin().map_err(cfg)?;
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(cli.timeout);
    tokio::time::timeout_at(deadline, get.wait_for_service(&rn.node))
        .await
        .map_err(|_| NodeError::Runtime(format!("no lifecycle services at {node}")))?;
    // get_state is idempotent: resending it until answered proves the reply path matched,
    // so the one change_state that follows is not lost.
    let before = call_idempotent(&get, msg::GetStateRequest::default(), deadline)
        .await?
        .current_state;
    let state = |s: &msg::State| serde_json::json!({"id": s.id, "label": s.label});
    Ok(match cli.what {
        What::Get => serde_json::json!({"success": true, "state": state(&before)}),
        What::List => {
            let r = call_idempotent(
                &list,
                msg::GetAvailableTransitionsRequest::default(),
                deadline,
            )
            .await?;
            let ts: Vec<_> = r
                .available_transitions
                .iter()
                .map(|d| {
                    serde_json::json!({"id": d.transition.id, "label": d.transition.label,
                        "start": d.start_state.label, "goal": d.goal_state.label})
                })
                .collect();
            serde_json::json!({"success": true, "state": state(&before), "transitions": ts})
        }
        What::Set { transition: word } => {
            let t = transition(&word)?;
            tokio::time::timeout_at(deadline, change.wait_for_service(&rn.node))
                .await
                .map_err(|_| NodeError::Runtime(format!("no {node}/change_state")))?;
            let r = call_once(&change, msg::ChangeStateRequest { transition: t }, deadline).await?;
            let after = call_idempotent(&get, msg::GetStateRequest::default(), deadline)
                .await?
                .current_state;
            serde_json::json!({"success": r.success, "transition": word,
                "before": state(&before), "state": state(&after)})
        }
        What::Wait { state: want } => {
            let mut now = before;
            while now.label != want && tokio::time::Instant::now() < deadline {
                tokio::time::sleep(Duration::from_millis(100)).await;
                now = call_idempotent(&get, msg::GetStateRequest::default(), deadline)
                    .await?
                    .current_state;
            }
            serde_json::json!({"success": now.label == want, "waited_for": want, "state": state(&now)})
        }
        What::ClearFault => {
            tokio::time::timeout_at(deadline, clear.wait_for_service(&rn.node))
                .await
                .map_err(|_| NodeError::Runtime(format!("no {node}/clear_fault")))?;
            let r = call_idempotent(&clear, TriggerRequest::default(), deadline).await?;
            serde_json::json!({"success": r.success, "message": r.message, "state": state(&before)})
        }
    })
}

fn main() -> std::process::ExitCode {
    let (own, ros) = RosArgs::split(std::env::args().collect());
    let cli = match pe_hybrid_nodes::cli::parse::<Cli>(&own) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let ros = match ros {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let json = cli.json;
    run_main(move || async move {
        let out = match run(cli, ros).await {
            Ok(o) => o,
            Err(e) => {
                if json {
                    let m = match &e {
                        NodeError::Config(m) | NodeError::Runtime(m) => m.clone(),
                    };
                    println!("{}", serde_json::json!({"success": false, "message": m}));
                }
                return Err(e);
            }
        };
        let ok = out["success"] == true;
        if json {
            println!("{out}");
        } else {
            let label = out["state"]["label"].as_str().unwrap_or("?");
            match (&out["transition"], &out["message"], &out["transitions"]) {
                (serde_json::Value::String(t), _, _) => {
                    println!("{t}: {} (now {label})", if ok { "done" } else { "refused" })
                }
                (_, serde_json::Value::String(m), _) => println!("clear_fault: {m}"),
                (_, _, serde_json::Value::Array(ts)) => {
                    println!("{label}; available:");
                    for t in ts {
                        println!("  {} [{}] -> {}", t["label"], t["id"], t["goal"]);
                    }
                }
                _ => println!("{label} [{}]", out["state"]["id"]),
            }
        }
        if ok {
            Ok(())
        } else {
            Err(NodeError::Runtime("refused".into()))
        }
    })
}
