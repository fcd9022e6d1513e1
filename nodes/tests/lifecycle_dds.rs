//! The managed-node (lifecycle) interface over DDS: a managed test node served by
//! `LifecycleServer` (callbacks below) and a client node, both in this process, on their
//! own DDS participants. The client calls every service, checks states, labels and
//! answers, and receives the transition events; once per service mapping (Enhanced, as
//! rmw_fastrtps, and Cyclone). Like suite_dds.rs, ignored by a plain `cargo test`: run by
//! tests/run_all.sh inside a network namespace with only `lo`.

#[allow(dead_code)]
mod common;

use futures::{Stream, StreamExt};
use pe_hybrid::lifecycle::{CallbackResult, Transition as T};
use pe_hybrid_msgs::lifecycle::*;
use pe_hybrid_msgs::{trigger_service_type, TriggerRequest, TriggerResponse};
use pe_hybrid_nodes::ros::args::RosArgs;
use pe_hybrid_nodes::ros::lifecycle::{LifecycleRequest, LifecycleServer};
use pe_hybrid_nodes::ros::params::NoParams;
use pe_hybrid_nodes::ros::{qos, RosNode};
use ros2_client::{Client, Message};
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::timeout;

/// The managed node's loop, shaped like a real node's: one `select!` over the lifecycle
/// and its own inputs. Its first configure raises an error; activate is refused while a
/// fault is latched; clear_fault clears one; a fault on `faults` drops it out of active.
async fn managed_node(mut lc: LifecycleServer, mut faults: mpsc::Receiver<()>) {
    let mut fault = false;
    let mut configured = false;
    let mut tick = tokio::time::interval(Duration::from_millis(4));
    loop {
        tokio::select! {
            _ = tick.tick() => {} // the node's own work, interleaved
            req = lc.next() => match req {
                LifecycleRequest::ChangeState(change) => {
                    lc.complete(change, |t| match t {
                        T::Configure if !std::mem::replace(&mut configured, true) => {
                            (CallbackResult::Error, "first configure fails".to_string())
                        }
                        T::Activate if fault => (CallbackResult::Failure, "fault latched".to_string()),
                        _ => (CallbackResult::Success, String::new()),
                    });
                }
                LifecycleRequest::ClearFault(call) => {
                    let r = if std::mem::take(&mut fault) {
                        Ok("fault cleared".to_string())
                    } else {
                        Err("no fault latched".to_string())
                    };
                    lc.answer_clear_fault(call, r);
                }
            },
            Some(()) = faults.recv() => {
                fault = true;
                lc.fail_from_active("test fault");
            }
        }
    }
}

/// A call; idempotent ones are resent after 2 s of silence (ros2-client's server can lose
/// the first reply to a new client, see docs/known-limits.md).
async fn call<Q: Message + Clone + 'static, A: Message + 'static>(
    c: &Client<Q, A>,
    q: Q,
    idempotent: bool,
) -> A {
    let (tries, wait) = if idempotent { (10, 2) } else { (1, 10) };
    for _ in 0..tries {
        let id = c.async_send_request(q.clone()).await.expect("request sent");
        if let Ok(Ok(a)) = timeout(Duration::from_secs(wait), c.async_receive_response(id)).await {
            return a;
        }
    }
    panic!("no reply");
}

fn request(id: u8, label: &str) -> ChangeStateRequest {
    ChangeStateRequest {
        transition: Transition {
            id,
            label: label.into(),
        },
    }
}

/// (id, label) pairs.
fn pairs(states: &[State]) -> Vec<(u8, &str)> {
    states.iter().map(|s| (s.id, s.label.as_str())).collect()
}

/// (transition id, transition label, start id, goal id) of each description.
fn described(d: &[TransitionDescription]) -> Vec<(u8, &str, u8, u8)> {
    d.iter()
        .map(|d| {
            (
                d.transition.id,
                d.transition.label.as_str(),
                d.start_state.id,
                d.goal_state.id,
            )
        })
        .collect()
}

async fn expect_events<S>(events: &mut S, want: &[(u8, &str, u8, u8)])
where
    S: Stream<Item = ros2_client::ReadResult<(TransitionEvent, ros2_client::MessageInfo)>> + Unpin,
{
    let mut got = Vec::new();
    while got.len() < want.len() {
        match timeout(Duration::from_secs(5), events.next()).await {
            Ok(Some(Ok((e, _)))) => got.push(e),
            Ok(_) => {}
            Err(_) => panic!("events: got {got:?}, want {want:?}"),
        }
    }
    let seen: Vec<_> = got
        .iter()
        .map(|e| {
            (
                e.transition.id,
                e.transition.label.as_str(),
                e.start_state.id,
                e.goal_state.id,
            )
        })
        .collect();
    assert_eq!(seen, want);
    for e in &got {
        assert!(e.timestamp > 0);
        for s in [&e.start_state, &e.goal_state] {
            let core = pe_hybrid::lifecycle::State::from_id(s.id).expect("a known state");
            assert_eq!(s.label, core.label());
        }
    }
}

async fn exercise(env: &pe_hybrid_nodes::ros::env::RosEnv) {
    // The managed node.
    let mut node =
        RosNode::<NoParams>::start_in("lc_node", "/pe_test", &RosArgs::default(), env.clone())
            .unwrap();
    let lc = LifecycleServer::new(&mut node).unwrap();
    node.spin().unwrap();
    let (fault_tx, fault_rx) = mpsc::channel(4);
    let managed = tokio::spawn(managed_node(lc, fault_rx));

    // The client.
    let mut rn =
        RosNode::<NoParams>::start_in("lc_client", "/pe_test", &RosArgs::default(), env.clone())
            .unwrap();
    let base = "/pe_test/lc_node";
    let change = rn
        .client::<ChangeStateRequest, ChangeStateResponse>(
            &format!("{base}/change_state"),
            &service_type("ChangeState"),
        )
        .unwrap();
    let get_state = rn
        .client::<GetStateRequest, GetStateResponse>(
            &format!("{base}/get_state"),
            &service_type("GetState"),
        )
        .unwrap();
    let states = rn
        .client::<GetAvailableStatesRequest, GetAvailableStatesResponse>(
            &format!("{base}/get_available_states"),
            &service_type("GetAvailableStates"),
        )
        .unwrap();
    let transitions = rn
        .client::<GetAvailableTransitionsRequest, GetAvailableTransitionsResponse>(
            &format!("{base}/get_available_transitions"),
            &service_type("GetAvailableTransitions"),
        )
        .unwrap();
    let graph = rn
        .client::<GetAvailableTransitionsRequest, GetAvailableTransitionsResponse>(
            &format!("{base}/get_transition_graph"),
            &service_type("GetAvailableTransitions"),
        )
        .unwrap();
    let clear = rn
        .client::<TriggerRequest, TriggerResponse>(
            &format!("{base}/clear_fault"),
            &trigger_service_type(),
        )
        .unwrap();
    let events = rn
        .subscription::<TransitionEvent>(&format!("{base}/transition_event"), qos::reliable(100))
        .unwrap();
    rn.spin().unwrap();
    let found = timeout(Duration::from_secs(20), async {
        change.wait_for_service(&rn.node).await;
        get_state.wait_for_service(&rn.node).await;
        states.wait_for_service(&rn.node).await;
        transitions.wait_for_service(&rn.node).await;
        graph.wait_for_service(&rn.node).await;
        clear.wait_for_service(&rn.node).await;
        events.wait_for_publisher(&rn.node).await;
    })
    .await;
    assert!(found.is_ok(), "lifecycle services not found");
    let mut events = Box::pin(events.async_stream());

    let state = || async {
        call(&get_state, GetStateRequest::default(), true)
            .await
            .current_state
    };
    let available = || async {
        call(
            &transitions,
            GetAvailableTransitionsRequest::default(),
            true,
        )
        .await
        .available_transitions
    };
    let change_to = |id: u8, label: &'static str| {
        let change = &change;
        async move { call(change, request(id, label), false).await.success }
    };

    // Queries, unconfigured.
    let s = state().await;
    assert_eq!((s.id, s.label.as_str()), (1, "unconfigured"));
    let all = call(&states, GetAvailableStatesRequest::default(), true).await;
    assert_eq!(
        pairs(&all.available_states),
        [
            (0, "unknown"),
            (1, "unconfigured"),
            (2, "inactive"),
            (3, "active"),
            (4, "finalized"),
            (10, "configuring"),
            (11, "cleaningup"),
            (12, "shuttingdown"),
            (13, "activating"),
            (14, "deactivating"),
            (15, "errorprocessing"),
        ]
    );
    assert_eq!(
        described(&available().await),
        [(1, "configure", 1, 10), (5, "shutdown", 1, 12)]
    );
    let g = call(&graph, GetAvailableTransitionsRequest::default(), true).await;
    assert_eq!(g.available_transitions.len(), 25);
    assert_eq!(
        described(&g.available_transitions[..2]),
        [(1, "configure", 1, 10), (10, "transition_success", 10, 2)]
    );

    // Refusals change nothing and send no event. A refusal is idempotent, so it is also the
    // way to make sure change_state's replies reach us before a real transition.
    assert!(!call(&change, request(0, "activate"), true).await.success);
    assert!(!change_to(T::Activate.id(), "").await);
    assert!(!change_to(0, "").await, "id 0 (create) is no transition");
    assert!(!change_to(T::OnConfigureSuccess.id(), "").await);
    assert!(!change_to(0, "transition_success").await);
    assert_eq!(state().await.id, 1);

    // configure by id: the first raises an error, through errorprocessing to unconfigured.
    assert!(!change_to(T::Configure.id(), "").await);
    expect_events(
        &mut events,
        &[
            (1, "configure", 1, 10),
            (12, "transition_error", 10, 15),
            (60, "transition_success", 15, 1),
        ],
    )
    .await;
    assert_eq!(state().await.id, 1);
    // configure by label (id 0, as `ros2 service call` sends it).
    assert!(change_to(0, "configure").await);
    expect_events(
        &mut events,
        &[(1, "configure", 1, 10), (10, "transition_success", 10, 2)],
    )
    .await;
    let s = state().await;
    assert_eq!((s.id, s.label.as_str()), (2, "inactive"));
    assert_eq!(
        described(&available().await),
        [
            (2, "cleanup", 2, 11),
            (3, "activate", 2, 13),
            (6, "shutdown", 2, 12)
        ]
    );

    // A fault while inactive latches (no transition); activate is then refused.
    fault_tx.send(()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert!(!change_to(0, "activate").await);
    expect_events(
        &mut events,
        &[(3, "activate", 2, 13), (31, "transition_failure", 13, 2)],
    )
    .await;
    assert_eq!(state().await.id, 2);
    let r = call(&clear, TriggerRequest::default(), true).await;
    assert!(r.success, "{r:?}");
    assert_eq!(r.message, "fault cleared");
    let r = call(&clear, TriggerRequest::default(), true).await;
    assert!(!r.success && r.message == "no fault latched", "{r:?}");

    // activate by id, then a fault drops the node to inactive through deactivate.
    assert!(change_to(T::Activate.id(), "").await);
    expect_events(
        &mut events,
        &[(3, "activate", 2, 13), (30, "transition_success", 13, 3)],
    )
    .await;
    let s = state().await;
    assert_eq!((s.id, s.label.as_str()), (3, "active"));
    assert_eq!(
        described(&available().await),
        [(4, "deactivate", 3, 14), (7, "shutdown", 3, 12)]
    );
    fault_tx.send(()).await.unwrap();
    expect_events(
        &mut events,
        &[(4, "deactivate", 3, 14), (40, "transition_success", 14, 2)],
    )
    .await;
    assert_eq!(state().await.id, 2);

    // Clear, activate, deactivate, cleanup, configure, shutdown by label.
    assert!(call(&clear, TriggerRequest::default(), true).await.success);
    assert!(change_to(0, "activate").await);
    assert!(change_to(0, "deactivate").await);
    assert!(change_to(T::Cleanup.id(), "").await);
    expect_events(
        &mut events,
        &[
            (3, "activate", 2, 13),
            (30, "transition_success", 13, 3),
            (4, "deactivate", 3, 14),
            (40, "transition_success", 14, 2),
            (2, "cleanup", 2, 11),
            (20, "transition_success", 11, 1),
        ],
    )
    .await;
    assert!(change_to(0, "configure").await);
    assert!(change_to(0, "shutdown").await);
    expect_events(
        &mut events,
        &[
            (1, "configure", 1, 10),
            (10, "transition_success", 10, 2),
            (6, "shutdown", 2, 12),
            (50, "transition_success", 12, 4),
        ],
    )
    .await;
    let s = state().await;
    assert_eq!((s.id, s.label.as_str()), (4, "finalized"));
    assert!(available().await.is_empty());
    assert!(!change_to(0, "configure").await);

    managed.abort();
}

#[test]
#[ignore = "starts DDS participants: run in a loopback-only network namespace (tests/run_all.sh)"]
fn every_lifecycle_service_and_event_over_both_service_mappings() {
    for (domain, rmw) in [(37, "rmw_fastrtps_cpp"), (38, "rmw_cyclonedds_cpp")] {
        // One thread, as the nodes run: the query task, the node's loop and the client
        // share it.
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(exercise(&common::loopback_env(domain, Some(rmw))));
        eprintln!("{rmw}: ok");
    }
}
