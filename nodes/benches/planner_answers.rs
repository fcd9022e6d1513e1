//! How soon the planner answers a `~/stop` and an action cancel while it solves a long plan,
//! as a benchmark that prints its figures. The suite runs in real time on the simulated arm
//! (plant bridge, both controllers, planner), and a client of this bench asks, in rounds:
//!
//! - `~/stop` 50 ms after asking `~/plan` to execute a 120 s `paper-rad` swing (the solve is
//!   then running), once with the arm hanging at rest and once while a 2 Hz swing runs (the
//!   stop then plans a controlled end of that swing);
//! - a cancel of an `~/execute_task` goal of the same swing 50 ms after it was accepted.
//!
//! It also times the long solve itself (`~/plan` without executing), for scale.
//!
//! `cargo bench -p pe_hybrid_nodes --bench planner_answers [-- ROUNDS]`. Needs root (or
//! unprivileged user namespaces): it runs every participant in a private network namespace
//! that has only loopback.

#[path = "common/netns.rs"]
mod netns;
#[path = "common/node.rs"]
mod node;

use pe_hybrid_msgs::*;
use pe_hybrid_nodes::ros::args::RosArgs;
use pe_hybrid_nodes::ros::env::RosEnv;
use pe_hybrid_nodes::ros::params::NoParams;
use pe_hybrid_nodes::ros::RosNode;
use ros2_client::Client;

use std::process::Child;
use std::time::{Duration, Instant};

const DOMAIN: u16 = 63;
/// The long swing's duration [s].
const LONG: f64 = 120.0;

fn node(exe: &str, extra: &[&str]) -> Child {
    let extra: Vec<String> = extra.iter().map(|a| a.to_string()).collect();
    node::spawn(exe, DOMAIN, &extra)
}

fn swing(preset: &str, duration: f64, frequency: f64, execute: bool) -> PlanTrajectoryRequest {
    PlanTrajectoryRequest {
        task: "swing".into(),
        preset: preset.into(),
        duration,
        frequency,
        execute,
        ..Default::default()
    }
}

/// Sends `req` and returns when its reply comes, with the time it took.
async fn call<Q: ros2_client::Message + Clone + 'static, A: ros2_client::Message + 'static>(
    c: &Client<Q, A>,
    req: Q,
) -> (A, Duration) {
    let t0 = Instant::now();
    let id = c.async_send_request(req).await.expect("request sent");
    let r = tokio::time::timeout(Duration::from_secs(60), c.async_receive_response(id))
        .await
        .expect("a reply within 60 s")
        .expect("a reply");
    (r, t0.elapsed())
}

/// Runs `long_call` (sending its request) for 50 ms; it must not have been answered by then.
async fn sent_for_50_ms<
    F: std::future::Future<Output = (PlanTrajectoryResponse, Duration)> + Unpin,
>(
    long_call: &mut F,
) {
    tokio::select! {
        _ = tokio::time::sleep(Duration::from_millis(50)) => {}
        (r, _) = long_call => panic!("the long solve answered within 50 ms: {}", r.message),
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// `p50, max` of `v` [ms].
fn figures(v: &mut [f64]) -> String {
    v.sort_by(f64::total_cmp);
    format!(
        "p50 {:.1} ms, max {:.1} ms over {} rounds",
        v[v.len() / 2],
        v[v.len() - 1],
        v.len()
    )
}

async fn bench(rounds: usize) {
    let env = RosEnv::from_lookup(|k| match k {
        "ROS_DOMAIN_ID" => Some(DOMAIN.to_string()),
        "ROS_AUTOMATIC_DISCOVERY_RANGE" => Some("LOCALHOST".into()),
        _ => None,
    })
    .expect("environment");
    let mut rn = RosNode::<NoParams>::start_in("bench_client", "/pe_arm", &RosArgs::default(), env)
        .expect("client node");
    let plan = rn
        .client::<PlanTrajectoryRequest, PlanTrajectoryResponse>(
            "planner/plan",
            &plan_trajectory_service_type(),
        )
        .expect("plan client");
    let stop = rn
        .client::<TriggerRequest, TriggerResponse>("planner/stop", &trigger_service_type())
        .expect("stop client");
    let action = rn
        .action_client::<ExecuteTaskGoal, ExecuteTaskResult, ExecuteTaskFeedback>(
            "planner/execute_task",
            &execute_task_action_type(),
        )
        .expect("action client");
    rn.spin().expect("spin");
    tokio::time::timeout(Duration::from_secs(30), async {
        plan.wait_for_service(&rn.node).await;
        stop.wait_for_service(&rn.node).await;
        action.goal_client().wait_for_service(&rn.node).await;
        action.cancel_client().wait_for_service(&rn.node).await;
    })
    .await
    .expect("the planner's services");
    // The plant bridge's model and joint states reach the planner.
    tokio::time::sleep(Duration::from_secs(3)).await;

    let long = || swing("paper-rad", LONG, 0.0, true);
    let (r, _) = call(&plan, swing("paper-rad", LONG, 0.0, false)).await;
    assert!(r.success, "{}", r.message);
    let solve_ms = r.solve_time * 1e3;

    let (mut at_rest, mut swinging, mut cancels, mut dropped) = (vec![], vec![], vec![], vec![]);
    // Executions asked for and stopped while solved that ran all the same.
    let mut ran = 0;
    for round in 0..rounds {
        // ~/stop while the long solve runs, the arm hanging at rest.
        let long_call = call(&plan, long());
        tokio::pin!(long_call);
        sent_for_50_ms(&mut long_call).await;
        let (s, took) = call(&stop, TriggerRequest::default()).await;
        assert!(s.success, "{}", s.message);
        at_rest.push(ms(took));
        let (r, long_took) = long_call.await;
        ran += usize::from(r.success);
        dropped.push(ms(long_took));
        if round == 0 {
            println!(
                "  ~/stop: {:?}; the ~/plan it stopped: {:?}",
                s.message, r.message
            );
        }

        // ~/stop while a swing runs and the long solve of the next one runs.
        let (r, _) = call(&plan, swing("paper-deg", 10.0, 2.0, true)).await;
        assert!(r.success, "{}", r.message);
        tokio::time::sleep(Duration::from_secs(1)).await;
        let long_call = call(&plan, long());
        tokio::pin!(long_call);
        sent_for_50_ms(&mut long_call).await;
        let (s, took) = call(&stop, TriggerRequest::default()).await;
        assert!(s.success && s.message.starts_with("plan "), "{}", s.message);
        swinging.push(ms(took));
        let (r, _) = long_call.await;
        ran += usize::from(r.success);
        if round == 0 {
            println!("  ~/stop of a swing: {:?}", s.message);
        }
        // The controlled end brings the arm to rest.
        tokio::time::sleep(Duration::from_secs(8)).await;

        // A cancel of a goal whose plan is being solved.
        let goal = ExecuteTaskGoal {
            task: "swing".into(),
            preset: "paper-rad".into(),
            duration: LONG,
            ..Default::default()
        };
        let (gid, accepted) = action.async_send_goal(goal).await.expect("goal sent");
        assert!(accepted.accepted, "goal refused");
        tokio::time::sleep(Duration::from_millis(50)).await;
        let t0 = Instant::now();
        let c = tokio::time::timeout(
            Duration::from_secs(60),
            action.async_cancel_goal(gid, ros2_client::builtin_interfaces::Time::ZERO),
        )
        .await
        .expect("a cancel reply within 60 s")
        .expect("a cancel reply");
        cancels.push(ms(t0.elapsed()));
        assert_eq!(c.goals_canceling.len(), 1, "{c:?}");
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
    println!("planner answers while it solves a 120 s paper-rad swing ({solve_ms:.0} ms a solve), real time on the simulated arm:");
    println!(
        "  ~/stop 50 ms into the solve, arm at rest: {}",
        figures(&mut at_rest)
    );
    println!(
        "  ~/stop 50 ms into the solve, a swing running: {}",
        figures(&mut swinging)
    );
    println!(
        "  cancel 50 ms into a goal's solve: {}",
        figures(&mut cancels)
    );
    println!("  the stopped ~/plan's reply: {}", figures(&mut dropped));
    println!(
        "  stopped while solved, executed all the same: {ran} of {}",
        2 * rounds
    );
}

/// The suite's processes, ended when this is dropped: also when the bench panics.
struct Nodes(Vec<Child>);

impl Drop for Nodes {
    fn drop(&mut self) {
        for n in &mut self.0 {
            let _ = n.kill();
            let _ = n.wait();
        }
    }
}

fn main() {
    let rounds = netns::seconds_in_loopback_netns(5.0) as usize;
    let mut nodes = Nodes(vec![
        node(env!("CARGO_BIN_EXE_pam_converter"), &[]),
        node(env!("CARGO_BIN_EXE_motor_stabilizer"), &[]),
        // The long swing is longer than the default `max_duration`.
        node(
            env!("CARGO_BIN_EXE_planner"),
            &["-p", "max_duration:=120.0"],
        ),
    ]);
    std::thread::sleep(Duration::from_secs(1));
    nodes.0.push(node(env!("CARGO_BIN_EXE_plant_bridge"), &[]));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(bench(rounds.max(1)));
}
