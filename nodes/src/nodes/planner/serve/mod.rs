//! The planner's loop: `~/plan`, the `~/execute_task` action, `~/stop`, and what they read
//! (joint states, the PAM's state, the motor's commands, the plant bridge's suite block).
//!
//! An execution (a goal, or a plan requested with `execute: true`) is followed until its
//! last step. A cancel, `~/stop` or a preempting goal ends it through a controlled end from
//! where the arm will be when that end takes over (docs/model.md §13), never by dropping the
//! arm: the controllers follow the running plan until then ([`PlanFollower`]).
//!
//! [`PlanFollower`]: pe_hybrid::control::PlanFollower

use super::mpc_loop::{CycleStats, MpcOutput, MpcOutputs, MpcThread};
use super::{failure, ignored_fields, interpret, solve, ArmState, PlannerParams, Request, Solved};
use crate::convert::{joint_trajectory_msg, planned_trajectory, policy_msg, trajectory_msg};
use crate::nodes::bridge_status::{self, BridgeStatus};
use crate::nodes::execution::{Execution, SolveReport};
use crate::nodes::{shutdown_signal, NodeError};
use crate::ros::diagnostics::Diagnostics;
use crate::ros::time::{to_seconds, to_time};
use crate::ros::{qos, Logger, RosNode};
use crate::topics;
use futures::{FutureExt, StreamExt};
use pe_hybrid::admission::Envelope;
use pe_hybrid::control::PlannedTrajectory;
use pe_hybrid::plan::plan;
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::rest::RestDetector;
use pe_hybrid::safety::SafetyConfig;
use pe_hybrid::stopping::{predicted_state, stop_task};
use pe_hybrid::State;
use pe_hybrid_msgs::*;
use ros2_client::action::{AsyncActionServer, ExecutingGoalHandle, GoalEndStatus};
use ros2_client::{Publisher, RmwRequestId};
use std::sync::Arc;
use std::time::{Duration, Instant};

mod events;
mod solves;
mod stop;

use solves::{Asker, PendingExecution, PendingPlan, SolveResults};

type Server = AsyncActionServer<ExecuteTaskGoal, ExecuteTaskResult, ExecuteTaskFeedback>;

/// A goal accepted while the arm moved with no plan in force: the planner brings the arm to
/// rest, and the goal is planned once it is there (from a state that is not stale), at most
/// [`REST_WAIT`] later.
struct Waiting {
    handle: ExecutingGoalHandle<ExecuteTaskGoal>,
    request: Request,
    mpc: bool,
    /// Plant time it came.
    since: f64,
}

/// How long a goal waits for the arm to come to rest [s of plant time].
const REST_WAIT: f64 = 10.0;

/// The plan the controllers follow, and its swing's `(frequency, amplitude, offset)`.
struct Running {
    plan: PlannedTrajectory,
    swing: Option<(f64, f64, f64)>,
}

/// The swing of a request, if it is one.
fn swing_of(request: &Request) -> Option<(f64, f64, f64)> {
    let Request::Plan(p) = request else {
        return None;
    };
    let (preset, overrides) = &**p;
    preset.to_spec(overrides).ok()?.kind.swing()
}

/// The plan request of a goal: the same fields, executed.
fn goal_request(g: &ExecuteTaskGoal) -> PlanTrajectoryRequest {
    PlanTrajectoryRequest {
        task: g.task.clone(),
        preset: g.preset.clone(),
        frequency: g.frequency,
        amplitude: g.amplitude,
        offset: g.offset,
        duration: g.duration,
        target_angle: g.target_angle,
        execute: true,
        mpc: g.mpc,
    }
}

/// The trajectory topics of the planner.
struct Outlets {
    traj: Publisher<HybridTrajectory>,
    joint: Publisher<JointTrajectory>,
}

impl Outlets {
    async fn publish(&self, msg: HybridTrajectory) -> Result<(), String> {
        let jt = joint_trajectory_msg(&msg);
        self.traj
            .async_publish(msg)
            .await
            .map_err(|e| format!("could not publish the trajectory: {e:?}"))?;
        // The standard layout is a courtesy: its failure does not fail the plan.
        let _ = self.joint.async_publish(jt).await;
        Ok(())
    }
}

/// Sends a goal's result, off the loop: it waits for the client's `get_result` (rclpy asks
/// right after acceptance; a client that never asks is given up on after a minute).
fn send_result(
    server: &Arc<Server>,
    goal: ExecutingGoalHandle<ExecuteTaskGoal>,
    status: GoalEndStatus,
    result: ExecuteTaskResult,
    log: Logger,
) {
    let server = Arc::clone(server);
    tokio::spawn(async move {
        let reason = result.end_reason.clone();
        let gid = goal.goal_id();
        match tokio::time::timeout(
            Duration::from_secs(60),
            server.send_result_response(goal, status, result),
        )
        .await
        {
            Ok(Ok(())) => log.info(&format!("goal {gid:?}: result sent ({reason})")),
            Ok(Err(e)) => log.warn(&format!("goal {gid:?}: result not sent: {e:?}")),
            Err(_) => log.warn(&format!(
                "goal {gid:?}: no get_result request within 60 s; result dropped"
            )),
        }
    });
}

/// An execution by receding horizon.
struct MpcRun {
    thread: MpcThread,
    stats: CycleStats,
    /// The execution's reference, k = 0..=N.
    reference: Vec<(f64, f64)>,
    /// The model it plans with: what the joint states sent to it are read with.
    model: pe_hybrid::model::ModelParams,
}

/// The next output of the MPC threads, or never without one.
async fn next_mpc(rx: &mut Option<MpcOutputs>) -> Option<(u64, MpcOutput)> {
    match rx {
        Some(r) => r.recv().await,
        None => std::future::pending().await,
    }
}

/// The loop's state.
struct Planner {
    rn: RosNode<PlannerParams>,
    log: Logger,
    diag: Diagnostics,
    out: Outlets,
    server: Arc<Server>,
    next_id: u64,
    arm: Option<ArmState>,
    /// The latest `PamState`: (torque, pressure); `None` before the first.
    last_pam: Option<(f64, f64)>,
    mismatch: Option<String>,
    suite_seen: bool,
    /// The executed plans sent that may still be in force, in the order sent (a new one
    /// takes over at its start: until then the one before it runs).
    sent: Vec<Running>,
    goal: Option<(ExecutingGoalHandle<ExecuteTaskGoal>, Execution)>,
    waiting: Option<Waiting>,
    mpc: Option<MpcRun>,
    /// The plant bridge's safety limits (from its suite block): the joint's range.
    safety: SafetyConfig,
    /// The plant bridge's status (from its diagnostics).
    bridge: Option<BridgeStatus>,
    /// The arm's recent angles: whether it is at rest.
    rest: RestDetector,
    /// The outputs of an MPC thread just started, for the loop to read.
    new_mpc: Option<MpcOutputs>,
    /// Where the solves off the loop send their results, and the next job's number.
    solved_tx: tokio::sync::mpsc::UnboundedSender<(u64, Result<Solved, String>)>,
    next_job: u64,
    /// The execution whose plan is being solved (one at a time: a newer one replaces it).
    solving: Option<PendingExecution>,
    /// The plans being solved for `~/plan` without `execute`.
    planning: Vec<PendingPlan>,
    /// `~/plan` replies to send.
    replies: Vec<(RmwRequestId, PlanTrajectoryResponse)>,
    /// The joint planned for (`joint_name`, fixed at start-up): read on every joint state
    /// without a copy of the parameters.
    joint: String,
}

impl Planner {
    /// An error, to the log and to `/diagnostics` (stamped with the arm's latest time).
    fn report_error(&mut self, msg: &str) {
        self.log.error(msg);
        let t = self.arm.map_or(0.0, |a| a.stamp);
        self.diag.report(DiagnosticStatus::ERROR, msg, &[], t);
    }

    fn new_id(&mut self) -> u64 {
        self.next_id += 1;
        self.next_id
    }

    /// What tasks may ask of the arm: its range (the bridge's), and the gentle limit holds
    /// stay within.
    fn envelope(&self, params: &PlannerParams) -> Envelope {
        Envelope::new(&self.safety, params.phases.lead_in_motor_limit)
    }

    /// Whether the arm moves with no plan in force (a fall, a push, a fault's release): a
    /// goal then waits for it to come to rest, and a plan request to execute is refused.
    fn moving_freely(&self) -> bool {
        let now = self.arm.map_or(0.0, |a| a.stamp);
        !self.in_force(now) && !self.rest.at_rest()
    }

    /// Why an execution cannot start now, naming what is missing.
    fn cannot_execute(&self, params: &PlannerParams) -> Option<String> {
        if let Some(b) = self.bridge.as_ref().filter(|b| !b.applies_commands()) {
            return Some(format!(
                "cannot execute: the plant bridge does not apply commands ({}: {})",
                b.mode, b.message
            ));
        }
        let fresh = self
            .arm
            .filter(|a| a.received.elapsed().as_secs_f64() <= params.state_timeout);
        if let Some(d) = &self.mismatch {
            Some(format!(
                "cannot execute: the planner's model differs from the plant bridge's ({d})"
            ))
        } else if fresh.is_none() {
            Some(format!(
                "cannot execute: no joint state from the arm on {} in the last {} s",
                self.rn
                    .names
                    .resolve(topics::JOINT_STATES)
                    .unwrap_or_default(),
                params.state_timeout
            ))
        } else if !self.suite_seen {
            Some(format!(
                "cannot execute: the plant bridge has not announced its model on {} yet",
                self.rn.names.resolve(topics::SUITE).unwrap_or_default()
            ))
        } else {
            None
        }
    }

    /// When a new executed plan (or a controlled end) takes over: `execute_lead` after the
    /// latest joint state.
    fn takeover_time(&self, params: &PlannerParams) -> f64 {
        self.arm.map_or(0.0, |a| a.stamp) + params.execute_lead
    }

    /// Where the arm will be at `t_s`: predicted along the plans in force, or as measured.
    fn state_at(&self, t_s: f64) -> Option<State> {
        let a = self.arm?;
        let model = self.rn.params().model;
        if self.sent.is_empty() {
            return Some(a.free_at(&model, t_s).0);
        }
        let plans: Vec<&PlannedTrajectory> = self.sent.iter().map(|r| &r.plan).collect();
        Some(predicted_state(
            &plans,
            t_s,
            a.state(&model),
            a.stamp,
            &pe_hybrid::model::HybridDynamics::new(&model),
        ))
    }

    /// Whether a sent plan is in force at `t` (has a step there).
    fn in_force(&self, t: f64) -> bool {
        self.sent
            .iter()
            .rev()
            .find(|r| r.plan.start <= t + 1e-9)
            .is_some_and(|r| r.plan.step_at(t).is_some())
    }

    /// Remembers a plan just sent; forgets those that can no longer be in force.
    fn remember(&mut self, plan: PlannedTrajectory, swing: Option<(f64, f64, f64)>) {
        let now = self.arm.map_or(0.0, |a| a.stamp);
        // Keep the newest plan that has started (it is in force), and every later one.
        let started = self.sent.iter().rposition(|r| r.plan.start <= now);
        if let Some(i) = started {
            self.sent.drain(..i);
        }
        self.sent.push(Running { plan, swing });
        if self.sent.len() > 4 {
            self.sent.remove(0);
        }
    }

    /// Takes the joint states that came while the loop was busy (a solve): in lockstep the
    /// plant runs much faster than real time.
    fn catch_up<S, X, E>(&mut self, js: &mut S)
    where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        while let Some(Some(Ok((m, _)))) = js.next().now_or_never() {
            let sample = crate::convert::joint_sample(&m, &self.joint);
            if let (Some(a), Some((theta, rate))) = (self.arm.as_mut(), sample) {
                let t = to_seconds(&m.header.stamp);
                if t >= a.stamp {
                    (a.stamp, a.theta, a.theta_dot) = (t, theta, rate);
                    a.received = Instant::now();
                    self.rest.push(t, theta);
                    if let Some((_, e)) = self.goal.as_mut() {
                        e.joint_state(t, theta, rate);
                    }
                }
            }
        }
    }

    /// Ends a receding horizon (its last policy runs on to its end), reporting its cycles.
    fn end_mpc(&mut self, why: &str) {
        let Some(mut run) = self.mpc.take() else {
            return;
        };
        run.thread.stop();
        let id = run.thread.plan_id;
        let summary = run.stats.summary(self.rn.params().model.dt);
        let msg = format!("plan {id}: receding horizon ended ({why}): {summary}");
        self.log.info(&msg);
        self.diag.report(
            DiagnosticStatus::OK,
            &msg,
            &[("plan_id", id.to_string())],
            self.arm.map_or(0.0, |a| a.stamp),
        );
        if let Some((_, e)) = self.goal.as_mut().filter(|(_, e)| e.plan_id() == id) {
            e.note(&summary);
        }
    }

    /// What an MPC thread handed back: a policy to publish, or its end. Returns whether the
    /// execution must be stopped (a cycle failed: its last policy would run out mid-task).
    async fn on_mpc(&mut self, id: u64, out: MpcOutput) -> bool {
        if self.mpc.as_ref().is_none_or(|m| m.thread.plan_id != id) {
            return false; // an ended execution's last outputs
        }
        match out {
            MpcOutput::Policy {
                policy,
                offset,
                cycle,
                iterations,
                skipped,
            } => {
                let run = self.mpc.as_mut().expect("checked");
                run.stats.push(cycle);
                run.stats.iterations += iterations;
                run.stats.skipped += skipped;
                // From the window's first task step on (past the end: the last one; an
                // empty reference gives an empty slice).
                let reference = &run.reference[offset.min(run.reference.len().saturating_sub(1))..];
                let msg = policy_msg(&policy, reference);
                if let Err(e) = self.out.traj.async_publish(msg).await {
                    self.log
                        .warn(&format!("plan {id}: policy not published: {e:?}"));
                }
                false
            }
            MpcOutput::Done => {
                self.end_mpc("the task's end is planned");
                false
            }
            MpcOutput::Failed(e) => {
                self.report_error(&format!(
                    "plan {id}: an MPC cycle failed ({e}); the execution ends through a controlled end"
                ));
                true
            }
        }
    }

    fn warn_if_late(&mut self, id: u64, t_s: f64) {
        // The plant ran while we solved (faster than real time in lockstep).
        if let Some(a) = self.arm {
            if a.stamp > t_s {
                let msg = format!(
                    "plan {id} was published {:.3} s after its start (raise execute_lead)",
                    a.stamp - t_s
                );
                self.log.warn(&msg);
                self.diag.report(DiagnosticStatus::WARN, &msg, &[], a.stamp);
            }
        }
    }

    /// Ends the goal waiting for rest, if any, for `why`, with `status`.
    fn end_waiting(&mut self, status: GoalEndStatus, reason: EndReason, why: &str) {
        if let Some(w) = self.waiting.take() {
            self.log.warn(&format!(
                "goal {:?} ended before it started: {why}",
                w.handle.goal_id()
            ));
            let mut r = Execution::aborted(why.to_string());
            r.end_reason = reason.into();
            send_result(&self.server, w.handle, status, r, self.log.clone());
        }
    }

    /// Ends the running goal at once as aborted, for `why` (the bridge stopped applying
    /// commands: nothing the planner sends can act).
    fn abort_goal(&mut self, why: &str) {
        let Some((h, mut e)) = self.goal.take() else {
            return;
        };
        if self.mpc.as_ref().map(|m| m.thread.plan_id) == Some(e.plan_id()) {
            self.end_mpc("the execution was aborted");
        }
        let t = self.arm.map_or(0.0, |a| a.stamp);
        if e.ending().is_none() {
            e.cut(EndReason::Aborted, t, None);
        }
        e.note(why);
        self.log
            .error(&format!("goal {:?} aborted: {why}", h.goal_id()));
        let mut r = e.result();
        r.success = false;
        r.end_reason = EndReason::Aborted.into();
        send_result(&self.server, h, GoalEndStatus::Aborted, r, self.log.clone());
    }

    /// The running goal's result, when it is complete at `t` (its plans over and the arm at
    /// rest or held), or aborted when the arm does not settle.
    fn finish_goal_if_over(&mut self, t: f64) {
        if let Some(why) = self.goal.as_ref().and_then(|(_, e)| e.unsettled(t)) {
            self.abort_goal(&why);
            return;
        }
        if !self.goal.as_ref().is_some_and(|(_, e)| e.settled(t)) {
            return;
        }
        let goal_plan = self.goal.as_ref().map(|(_, e)| e.plan_id());
        if self.mpc.as_ref().map(|m| m.thread.plan_id) == goal_plan {
            self.end_mpc("the execution ended");
        }
        let (h, e) = self.goal.take().expect("checked");
        let status = match e.ending() {
            None => GoalEndStatus::Succeeded,
            Some(EndReason::Canceled) => GoalEndStatus::Canceled,
            Some(_) => GoalEndStatus::Aborted,
        };
        if e.ending() != Some(EndReason::Canceled) {
            let _ = self
                .server
                .publish_feedback(h.clone(), e.feedback())
                .now_or_never();
        }
        let r = e.result();
        self.log.info(&format!(
            "goal {:?} over ({}): RMS {:.4} rad over {} samples, PAM share {:.3}",
            h.goal_id(),
            r.end_reason,
            r.rms_error,
            r.samples,
            r.pam_share
        ));
        send_result(&self.server, h, status, r, self.log.clone());
    }
}

pub async fn run() -> Result<(), NodeError> {
    let mut rn =
        RosNode::<PlannerParams>::start("planner", "/pe_arm").map_err(NodeError::Config)?;
    let cfg = |e: String| NodeError::Config(e);
    let plan_server = rn
        .server::<PlanTrajectoryRequest, PlanTrajectoryResponse>(
            "~/plan",
            &plan_trajectory_service_type(),
        )
        .map_err(cfg)?;
    let action = rn
        .action_server::<ExecuteTaskGoal, ExecuteTaskResult, ExecuteTaskFeedback>(
            "~/execute_task",
            &execute_task_action_type(),
        )
        .map_err(cfg)?;
    let stop_server = rn
        .server::<TriggerRequest, TriggerResponse>("~/stop", &trigger_service_type())
        .map_err(cfg)?;
    let out = Outlets {
        traj: rn
            .publisher::<HybridTrajectory>("~/trajectory", qos::plans())
            .map_err(cfg)?,
        joint: rn
            .publisher::<JointTrajectory>("~/joint_trajectory", qos::plans())
            .map_err(cfg)?,
    };
    let js_sub = rn
        .subscription::<JointState>(topics::JOINT_STATES, qos::reliable(10))
        .map_err(cfg)?;
    let pam_sub = rn
        .subscription::<PamState>(topics::PAM_STATE, qos::reliable(10))
        .map_err(cfg)?;
    let motor_sub = rn
        .subscription::<MotorCommand>(topics::MOTOR_COMMAND, qos::reliable(50))
        .map_err(cfg)?;
    let suite_sub = rn
        .subscription::<StringMsg>(topics::SUITE, qos::latched())
        .map_err(cfg)?;
    let (diag_sub, bridge_name) = bridge_status::subscribe(&mut rn).map_err(cfg)?;
    let diag = rn.diagnostics().map_err(cfg)?;
    rn.spin().map_err(cfg)?;
    let log = rn.logger.clone();
    log.info(&format!(
        "serving {}, {} and {} ({:?} service mapping)",
        rn.names.resolve("~/plan").unwrap_or_default(),
        rn.names.resolve("~/execute_task").unwrap_or_default(),
        rn.names.resolve("~/stop").unwrap_or_default(),
        rn.env.service_mapping()
    ));
    let next_id: u64 = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as u64)
        .unwrap_or(1)
        * 1000;
    let mut js = Box::pin(js_sub.async_stream());
    let mut pam = Box::pin(pam_sub.async_stream());
    let mut motor = Box::pin(motor_sub.async_stream());
    let mut requests = Box::pin(plan_server.receive_request_stream());
    let mut stops = Box::pin(stop_server.receive_request_stream());
    let mut suites = Box::pin(suite_sub.async_stream());
    let mut diags = Box::pin(diag_sub.async_stream());
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let (solved_tx, mut solved_rx): (_, SolveResults) = tokio::sync::mpsc::unbounded_channel();
    let mut p = Planner {
        rn,
        log,
        diag,
        out,
        server: Arc::new(AsyncActionServer::new(action)),
        next_id,
        arm: None,
        last_pam: None,
        mismatch: None,
        suite_seen: false,
        sent: Vec::new(),
        goal: None,
        waiting: None,
        mpc: None,
        new_mpc: None,
        safety: SafetyConfig::default(),
        bridge: None,
        rest: RestDetector::default(),
        solved_tx,
        next_job: 0,
        solving: None,
        planning: Vec::new(),
        replies: Vec::new(),
        joint: String::new(),
    };
    p.joint = p.rn.params().joint_name;
    let mut mpc_rx: Option<MpcOutputs> = None;
    p.diag.report(DiagnosticStatus::OK, "ready", &[], 0.0);
    let mut feedback =
        tokio::time::interval(Duration::from_secs_f64(1.0 / p.rn.params().feedback_rate));
    feedback.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let server = Arc::clone(&p.server);

    loop {
        if let Some(rx) = p.new_mpc.take() {
            mpc_rx = Some(rx);
        }
        tokio::select! {
            _ = &mut shutdown => break,
            Some((job, r)) = solved_rx.recv() => p.on_solved(job, r).await,
            out = next_mpc(&mut mpc_rx) => match out {
                Some((id, o)) => p.on_mpc_output(id, o, &mut js).await,
                None => mpc_rx = None,
            },
            Some(Ok((m, _))) = pam.next() => p.on_pam_state(&m),
            Some(Ok((m, _))) = motor.next() => p.on_motor_command(&m),
            Some(Ok((m, _))) = suites.next() => p.on_suite(&m.data),
            Some(Ok((m, _))) = diags.next() => {
                if let Some(status) = BridgeStatus::from_diagnostics(&m, &bridge_name) {
                    p.on_bridge_status(status).await;
                }
            }
            Some(Ok((m, _))) = js.next() => p.on_joint_state(&m),
            _ = feedback.tick() => p.on_feedback_tick().await,
            Ok(handle) = server.receive_new_goal() => p.on_new_goal(handle, &mut js).await,
            Ok(cancel) = server.receive_cancel_request() => p.on_cancel(cancel, &mut js).await,
            Some(Ok((id, _))) = stops.next() => p.on_stop(id, &stop_server, &mut js).await,
            Some(r) = requests.next() => match r {
                Ok((id, req)) => p.serve_plan(id, req),
                Err(e) => p.log.warn(&format!("bad service request: {e:?}")),
            },
        }
        for (id, reply) in std::mem::take(&mut p.replies) {
            if let Err(e) = plan_server.async_send_response(id, reply).await {
                p.log.warn(&format!("could not send the reply: {e:?}"));
            }
        }
    }
    p.end_mpc("shutting down");
    p.log.info("shutting down");
    Ok(())
}
