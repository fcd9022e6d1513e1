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

/// The results of the solves running off the loop, each with its job's number.
type SolveResults = tokio::sync::mpsc::UnboundedReceiver<(u64, Result<Solved, String>)>;

/// Who waits for an execution's plan.
enum Asker {
    /// An accepted goal of `~/execute_task`.
    Goal(ExecutingGoalHandle<ExecuteTaskGoal>),
    /// A `~/plan` request with `execute`.
    Service(RmwRequestId, PlanTrajectoryRequest),
}

/// An execution whose plan is being solved off the loop, and what was decided before.
struct PendingExecution {
    job: u64,
    asker: Asker,
    mpc: bool,
    /// When it would take over had the solve been instant, and whether a plan in force
    /// then is spliced (the new plan starts from where that one takes the arm).
    t_guess: f64,
    splice: bool,
    swing: Option<(f64, f64, f64)>,
    solver: Option<pe_hybrid::ilqg::Settings>,
}

impl PendingExecution {
    fn who(&self) -> String {
        match &self.asker {
            Asker::Goal(h) => format!("goal {:?}", h.goal_id()),
            Asker::Service(..) => "a ~/plan request".into(),
        }
    }
}

/// A plan that is not executed, being solved off the loop for `~/plan`.
struct PendingPlan {
    job: u64,
    id: RmwRequestId,
    req: PlanTrajectoryRequest,
}

/// The controlled end of what `sent` runs at `t_s`, as a task to solve (`None`: it is
/// ending at rest by itself).
fn stop_spec(
    sent: &[Running],
    t_s: f64,
    arm: &ArmState,
    params: &PlannerParams,
) -> Result<Option<StopWork>, String> {
    let preset = Preset::builtin(&params.swing_preset).map_err(|e| e.to_string())?;
    let base = preset
        .to_spec(&Overrides::default())
        .map_err(|e| e.to_string())?;
    let measured = if sent.is_empty() {
        arm.free_at(&params.model, t_s)
    } else {
        (arm.state(&params.model), arm.stamp)
    };
    let spec = stop_task(
        &sent.iter().map(|r| (&r.plan, r.swing)).collect::<Vec<_>>(),
        t_s,
        measured,
        &pe_hybrid::model::HybridDynamics::new(&params.model),
        base.weights,
        base.motor_limit,
        &params.phases,
    );
    Ok(spec.map(|spec| StopWork {
        spec,
        solver: preset.solver,
        t_s,
    }))
}

/// A controlled end to solve.
struct StopWork {
    spec: pe_hybrid::task::TaskSpec,
    solver: pe_hybrid::ilqg::Settings,
    /// When it takes over.
    t_s: f64,
}

impl StopWork {
    /// Solves it off the executor: its trajectory message (starting at `t_s`, plan id 0) and
    /// the solve's time [ms].
    async fn solve(self, params: &PlannerParams) -> Result<(HybridTrajectory, f64), String> {
        let (model, spec, solver, t_s) = (params.model, self.spec, self.solver, self.t_s);
        let p = tokio::task::spawn_blocking(move || plan(&model, &spec, &solver, |_| {}))
            .await
            .map_err(|e| format!("solver task failed: {e}"))?
            .map_err(|e| format!("solver: {e}"))?;
        Ok((trajectory_msg(&p, 0, Some(t_s)), p.metrics.solve_ms))
    }
}

/// What a stop decided at once: its answer, and the controlled end still to solve.
struct StopTaken {
    answer: String,
    work: Option<(u64, StopWork)>,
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
}

impl Planner {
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
            if let (Some(a), Some(&theta), Some(&rate)) =
                (self.arm.as_mut(), m.position.first(), m.velocity.first())
            {
                let t = to_seconds(&m.header.stamp);
                if t >= a.stamp && theta.is_finite() && rate.is_finite() {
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

    /// Starts solving `request` from `x0` off the loop; its result comes back with the
    /// returned job number.
    fn spawn_solve(&mut self, request: Request, x0: Option<State>, params: &PlannerParams) -> u64 {
        self.next_job += 1;
        let job = self.next_job;
        let tx = self.solved_tx.clone();
        let (model, phases) = (params.model, params.phases);
        tokio::task::spawn_blocking(move || {
            // A job dropped meanwhile (stopped, canceled, replaced) has no receiver to care.
            let _ = tx.send((job, solve(&request, x0, &model, &phases)));
        });
        job
    }

    /// Starts solving an executed plan for `request`, off the loop: while a plan runs, the
    /// new one takes over `execute_lead` after the latest joint state, from where the arm
    /// will be then; otherwise it starts `execute_lead` after the latest joint state once
    /// solved ([`Self::finish_execute`]). An execution still being solved is replaced.
    fn start_execute(&mut self, request: Request, mpc: bool, asker: Asker, params: &PlannerParams) {
        let solver = match &request {
            Request::Plan(p) => Some(p.0.solver),
            Request::Excite(_) => None,
        };
        let t_guess = self.takeover_time(params);
        let splice = self.in_force(t_guess);
        let x0 = self.state_at(t_guess);
        let swing = swing_of(&request);
        let who = match &asker {
            Asker::Goal(h) => format!("goal {:?}", h.goal_id()),
            Asker::Service(..) => "a ~/plan request".into(),
        };
        self.drop_solving(
            GoalEndStatus::Aborted,
            EndReason::Preempted,
            &format!("replaced by {who} before its plan was out"),
        );
        let job = self.spawn_solve(request, x0, params);
        self.solving = Some(PendingExecution {
            job,
            asker,
            mpc,
            t_guess,
            splice,
            swing,
            solver,
        });
    }

    /// Ends the execution being solved, if any, for `why`: its result is dropped when it
    /// comes, and nothing of it runs.
    fn drop_solving(&mut self, status: GoalEndStatus, reason: EndReason, why: &str) {
        let Some(pending) = self.solving.take() else {
            return;
        };
        self.log.warn(&format!(
            "{} ended before its plan was out: {why}",
            pending.who()
        ));
        match pending.asker {
            Asker::Goal(handle) => {
                let mut r = Execution::aborted(why.to_string());
                r.end_reason = reason.into();
                send_result(&self.server, handle, status, r, self.log.clone());
            }
            Asker::Service(id, _) => self
                .replies
                .push((id, failure(format!("not executed: {why}")))),
        }
    }

    /// Publishes the executed plan a solve gave for `pending` (and starts its receading
    /// horizon).
    async fn finish_execute(
        &mut self,
        pending: &PendingExecution,
        solved: Solved,
        params: &PlannerParams,
    ) -> Result<(Solved, PlannedTrajectory), String> {
        self.envelope(params)
            .check_plan(&solved.msg.theta, solved.msg.dt)?;
        let t_s = if pending.splice {
            pending.t_guess
        } else {
            self.takeover_time(params)
        };
        let id = self.new_id();
        let mut msg = solved.msg.clone();
        msg.plan_id = id;
        msg.header = Header::at(to_time(t_s));
        let plan = planned_trajectory(&msg)?.ok_or("the plan has no start")?;
        self.out.publish(msg).await?;
        self.warn_if_late(id, t_s);
        self.remember(plan.clone(), pending.swing);
        // A new execution ends the receding horizon of the one before (its last policy
        // runs until the new plan takes over).
        self.end_mpc("a new plan took over");
        if pending.mpc {
            let (Some(p), Some(solver)) = (solved.plan.as_deref(), pending.solver) else {
                return Err("mpc: only a swing or a swing-up runs by receding horizon".into());
            };
            let m = pe_hybrid::mpc::Mpc::new(&params.model, p, id, t_s, params.mpc, solver)
                .map_err(|e| format!("mpc: {e}"))?;
            let (thread, outputs) =
                MpcThread::spawn(m, id, t_s).map_err(|e| format!("mpc: no thread: {e}"))?;
            self.log.info(&format!(
                "plan {id}: receding horizon of {} s, {} iterations a cycle, from t = {t_s:.3} s",
                params.mpc.horizon, params.mpc.iterations
            ));
            self.mpc = Some(MpcRun {
                thread,
                stats: CycleStats::default(),
                reference: p.reference.clone(),
                model: params.model,
            });
            self.new_mpc = Some(outputs);
        }
        Ok((solved, plan))
    }

    /// A solve's result: the execution or the `~/plan` request it was for goes on. The
    /// result of a job dropped meanwhile is dropped.
    async fn on_solved(&mut self, job: u64, result: Result<Solved, String>) {
        let params = self.rn.params();
        if let Some(pending) = self.solving.take_if(|p| p.job == job) {
            let outcome = match result {
                Ok(solved) => self.finish_execute(&pending, solved, &params).await,
                Err(e) => Err(e),
            };
            match pending.asker {
                Asker::Goal(handle) => self.goal_planned(handle, outcome),
                Asker::Service(id, req) => {
                    let outcome =
                        outcome.map(|(solved, plan)| (solved, plan.plan_id, Some(plan.start)));
                    let reply = self.plan_reply(&req, outcome);
                    self.replies.push((id, reply));
                }
            }
        } else if let Some(i) = self.planning.iter().position(|p| p.job == job) {
            let pending = self.planning.remove(i);
            let envelope = self.envelope(&params);
            let outcome = match result.and_then(|solved| {
                envelope
                    .check_plan(&solved.msg.theta, solved.msg.dt)
                    .map(|()| solved)
            }) {
                Err(e) => Err(e),
                Ok(solved) => {
                    let id = self.new_id();
                    let mut msg = solved.msg.clone();
                    msg.plan_id = id;
                    msg.header = Header::at(to_time(0.0));
                    self.out.publish(msg).await.map(|()| (solved, id, None))
                }
            };
            let reply = self.plan_reply(&pending.req, outcome);
            self.replies.push((pending.id, reply));
        } else {
            self.log
                .debug(&format!("solve {job}: its execution was dropped meanwhile"));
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
                let msg = format!(
                    "plan {id}: an MPC cycle failed ({e}); the execution ends through a controlled end"
                );
                self.log.error(&msg);
                self.diag.report(
                    DiagnosticStatus::ERROR,
                    &msg,
                    &[],
                    self.arm.map_or(0.0, |a| a.stamp),
                );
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

    /// Ends whatever runs through a controlled end, for `reason`: decided at once (the
    /// answer says what happens), then its controlled end solved and published.
    async fn stop<S, X, E>(
        &mut self,
        reason: EndReason,
        params: &PlannerParams,
        js: &mut S,
    ) -> Result<String, String>
    where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        let taken = self.take_stop(reason, params)?;
        self.finish_stop(taken.work, reason, params, js).await?;
        Ok(taken.answer)
    }

    /// Decides a stop for `reason` without solving anything: what the answer says, and the
    /// controlled end to solve (its plan id chosen now).
    fn take_stop(
        &mut self,
        reason: EndReason,
        params: &PlannerParams,
    ) -> Result<StopTaken, String> {
        let arm = self.arm.ok_or("no joint state from the arm yet")?;
        let t_s = self.takeover_time(params);
        let still = arm.theta.abs() < 0.05 && arm.theta_dot.abs() < 0.05;
        let active = self
            .sent
            .iter()
            .any(|r| !r.plan.finished(arm.stamp) || r.plan.span.hold_at_end);
        if !active && still && self.goal.is_none() {
            return Ok(StopTaken {
                answer: "nothing to stop: the arm hangs at rest".into(),
                work: None,
            });
        }
        // The stop is decided on the offline plan (an MPC's policies are not in `sent`: its
        // phases and task time are the plan's).
        let work = match stop_spec(&self.sent, t_s, &arm, params) {
            Ok(w) => w,
            Err(e) => return Err(self.no_controlled_end(reason, t_s, e)),
        };
        let Some(work) = work else {
            if let Some((_, e)) = self.goal.as_mut() {
                e.cut(reason, t_s, None);
            }
            let answer =
                "the plan was already in its controlled end: it finishes at rest".to_string();
            self.log.info(&format!("{reason}: {answer}"));
            return Ok(StopTaken { answer, work: None });
        };
        // While it is solved no policy goes out (the MPC ends first: a later policy would
        // replace the controlled end). An execution already in its controlled end keeps its
        // MPC, which runs on to the end.
        self.end_mpc(reason.as_str());
        let id = self.new_id();
        let answer = format!("plan {id} brings the arm to rest from t = {t_s:.3} s");
        Ok(StopTaken {
            answer,
            work: Some((id, work)),
        })
    }

    /// The goal cut short with no controlled end: the plan in force runs on to its own end
    /// (or hold), and the goal ends for `reason` then, never as completed.
    fn no_controlled_end(&mut self, reason: EndReason, t_s: f64, e: String) -> String {
        if let Some((_, g)) = self.goal.as_mut() {
            g.cut(reason, t_s, None);
            g.note(&format!("no controlled end could be planned ({e})"));
        }
        let msg = format!("{reason}: no controlled end could be planned ({e}); the plan in force runs on to its end");
        self.log.error(&msg);
        self.diag.report(
            DiagnosticStatus::ERROR,
            &msg,
            &[],
            self.arm.map_or(0.0, |a| a.stamp),
        );
        e
    }

    /// Solves and publishes the controlled end a stop decided.
    async fn finish_stop<S, X, E>(
        &mut self,
        work: Option<(u64, StopWork)>,
        reason: EndReason,
        params: &PlannerParams,
        js: &mut S,
    ) -> Result<(), String>
    where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        let Some((id, work)) = work else {
            return Ok(());
        };
        let t_s = work.t_s;
        let (mut msg, solve_ms) = match work.solve(params).await {
            Ok(x) => x,
            Err(e) => return Err(self.no_controlled_end(reason, t_s, e)),
        };
        msg.plan_id = id;
        let plan = planned_trajectory(&msg)?.ok_or("the stop has no start")?;
        let secs = plan.len() as f64 * plan.dt;
        self.out.publish(msg).await?;
        self.catch_up(js);
        self.warn_if_late(id, t_s);
        if let Some((_, e)) = self.goal.as_mut() {
            e.cut(reason, t_s, Some(plan.clone()));
        }
        self.remember(plan, None);
        self.log.info(&format!(
            "{reason}: plan {id} brings the arm to rest from t = {t_s:.3} s ({secs:.1} s, solved in {solve_ms:.1} ms)"
        ));
        Ok(())
    }

    /// A goal's plan is solved and out (or could not be had): it is followed from its
    /// start, and the goal it takes over from ends then. If it failed, the goal running
    /// goes on.
    fn goal_planned(
        &mut self,
        handle: ExecutingGoalHandle<ExecuteTaskGoal>,
        outcome: Result<(Solved, PlannedTrajectory), String>,
    ) {
        let gid = handle.goal_id();
        let (solved, plan) = match outcome {
            Ok(x) => x,
            Err(e) => {
                self.log.warn(&format!("goal {gid:?} aborted: {e}"));
                send_result(
                    &self.server,
                    handle,
                    GoalEndStatus::Aborted,
                    Execution::aborted(e),
                    self.log.clone(),
                );
                return;
            }
        };
        let t_s = plan.start;
        let report = SolveReport {
            cost: solved.cost,
            iterations: solved.iterations as u32,
            solve_time: solved.solve_ms * 1e-3,
            n_steps: solved.n_steps as u32,
            message: format!(
                "{}: {} steps, plan {}",
                solved.what, solved.n_steps, plan.plan_id
            ),
        };
        self.log.info(&format!(
            "goal {gid:?}: {}, executing at t = {t_s:.3} s",
            report.message
        ));
        let mut msg = solved.msg;
        msg.plan_id = plan.plan_id;
        msg.header = Header::at(to_time(t_s));
        let old = self
            .goal
            .replace((handle, Execution::new(plan, &msg, report)));
        if let Some((h, mut e)) = old {
            let status = match e.ending() {
                // Already ending (canceled, stopped): it keeps its reason.
                Some(EndReason::Canceled) => GoalEndStatus::Canceled,
                Some(_) => GoalEndStatus::Aborted,
                None => {
                    e.cut(EndReason::Preempted, t_s, None);
                    GoalEndStatus::Aborted
                }
            };
            self.log
                .info(&format!("goal {:?} preempted by goal {gid:?}", h.goal_id()));
            send_result(&self.server, h, status, e.result(), self.log.clone());
        }
    }

    /// Takes a `~/plan` request: its reply now when it is refused, or later (in
    /// `replies`) once it is solved off the loop.
    fn serve_plan(&mut self, id: RmwRequestId, req: PlanTrajectoryRequest) {
        let params = self.rn.params();
        let stamp = self.arm.map_or(0.0, |a| a.stamp);
        let request = match interpret(&req, &params, &self.envelope(&params)) {
            Ok(r) => r,
            Err(message) => {
                self.log.warn(&format!("rejected request: {message}"));
                self.diag.report(
                    DiagnosticStatus::WARN,
                    &format!("rejected request: {message}"),
                    &[],
                    stamp,
                );
                return self.replies.push((id, failure(message)));
            }
        };
        if !req.execute {
            let job = self.spawn_solve(request, None, &params);
            return self.planning.push(PendingPlan { job, id, req });
        }
        let busy = if let Some((h, _)) = &self.goal {
            Some(format!("cannot execute: goal {:?} of ~/execute_task is executing (cancel it, or call ~/stop)", h.goal_id()))
        } else if let Some(p) = &self.solving {
            Some(format!(
                "cannot execute: the plan of {} is being solved (cancel it, or call ~/stop)",
                p.who()
            ))
        } else if let Some(message) = self.cannot_execute(&params) {
            Some(message)
        } else if self.moving_freely() {
            Some("cannot execute: the arm is moving with no plan in force; call again once it has come to rest (an action goal waits for it)".to_string())
        } else {
            None
        };
        if let Some(message) = busy {
            self.log.warn(&message);
            return self.replies.push((id, failure(message)));
        }
        let mpc = req.mpc;
        self.start_execute(request, mpc, Asker::Service(id, req), &params);
    }

    /// The reply to a `~/plan` request once solved: the plan's figures, or why it failed.
    fn plan_reply(
        &mut self,
        req: &PlanTrajectoryRequest,
        outcome: Result<(Solved, u64, Option<f64>), String>,
    ) -> PlanTrajectoryResponse {
        let stamp = self.arm.map_or(0.0, |a| a.stamp);
        let (p, id, start) = match outcome {
            Err(e) => return failure(e),
            Ok(x) => x,
        };
        let ignored = ignored_fields(req);
        let message = format!(
            "{}: {} steps, cost {:.6e}, {} iterations, {:.1} ms, {}{}{}",
            p.what,
            p.n_steps,
            p.cost,
            p.iterations,
            p.solve_ms,
            p.stop,
            start.map_or(String::new(), |s| format!(", executing at t = {s:.3} s")),
            if ignored.is_empty() {
                String::new()
            } else {
                format!("; ignored: {}", ignored.join(", "))
            }
        );
        self.log.info(&message);
        let (level, what) = if p.converged {
            (DiagnosticStatus::OK, "last plan converged")
        } else {
            (DiagnosticStatus::WARN, "last plan did not converge")
        };
        self.diag.report(
            level,
            what,
            &[
                ("plan_id", id.to_string()),
                ("cost", format!("{:.6e}", p.cost)),
                ("iterations", p.iterations.to_string()),
                ("stop", p.stop.clone()),
            ],
            stamp,
        );
        PlanTrajectoryResponse {
            success: true,
            message,
            plan_id: id,
            cost: p.cost,
            iterations: p.iterations as u32,
            solve_time: p.solve_ms * 1e-3,
            n_steps: p.n_steps as u32,
        }
    }

    /// Sends the controllers a plan that ends at once, so that they drop what they follow
    /// (the bridge stopped applying commands: when it is activated again, no plan of before
    /// may act on an arm that has moved since).
    async fn release(&mut self, params: &PlannerParams) {
        self.end_mpc("the plant bridge stopped applying commands");
        let Some(a) = self.arm else { return };
        let id = self.new_id();
        let start = self.takeover_time(params);
        let msg = crate::convert::release_msg(id, start, params.model.dt, a.theta);
        match self.out.publish(msg).await {
            Ok(()) => self.sent.clear(),
            Err(e) => self
                .log
                .warn(&format!("could not release the controllers: {e}")),
        }
    }

    /// Brings an arm that moves with nothing planned to rest: a controlled end (a brake to a
    /// stop within the gentle limit, then lowered to the hanging arm) from where it is.
    async fn bring_to_rest<S, X, E>(&mut self, params: &PlannerParams, js: &mut S)
    where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        let Some(arm) = self.arm else { return };
        let t_s = self.takeover_time(params);
        let solved = match stop_spec(&[], t_s, &arm, params) {
            Ok(Some(work)) => work.solve(params).await.map(Some),
            Ok(None) => Ok(None),
            Err(e) => Err(e),
        };
        match solved {
            Ok(Some((mut msg, solve_ms))) => {
                let id = self.new_id();
                msg.plan_id = id;
                match planned_trajectory(&msg) {
                    Ok(Some(plan)) => {
                        if let Err(e) = self.out.publish(msg).await {
                            self.log
                                .warn(&format!("could not bring the arm to rest: {e}"));
                            return;
                        }
                        self.catch_up(js);
                        self.log.info(&format!(
                            "plan {id} brings the moving arm to rest from t = {t_s:.3} s ({solve_ms:.1} ms)"
                        ));
                        self.remember(plan, None);
                    }
                    other => self
                        .log
                        .warn(&format!("no plan to bring the arm to rest: {other:?}")),
                }
            }
            Ok(None) => {}
            Err(e) => self
                .log
                .warn(&format!("could not bring the arm to rest: {e}")),
        }
    }

    /// Plans `executing` off the loop; a goal it preempts ends once its plan is out, from
    /// its start (if the new one fails, the old one goes on).
    fn begin_goal(
        &mut self,
        executing: ExecutingGoalHandle<ExecuteTaskGoal>,
        request: Request,
        mpc: bool,
        params: &PlannerParams,
    ) {
        self.start_execute(request, mpc, Asker::Goal(executing), params);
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
    };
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
                Some((id, o)) => {
                    if p.on_mpc(id, o).await {
                        let params = p.rn.params();
                        if let Err(e) = p.stop(EndReason::Aborted, &params, &mut js).await {
                            p.log.error(&format!("no controlled end after the failed MPC cycle ({e})"));
                        }
                        p.end_mpc("a cycle failed");
                    }
                }
                None => mpc_rx = None,
            },
            Some(Ok((m, _))) = pam.next() => {
                if m.torque.is_finite() {
                    p.last_pam = Some((m.torque, m.pressure));
                    if let Some((_, e)) = p.goal.as_mut() {
                        e.pam(to_seconds(&m.header.stamp), m.torque);
                    }
                }
            }
            Some(Ok((m, _))) = motor.next() => {
                if let Some((_, e)) = p.goal.as_mut() {
                    e.motor(m.plan_id, to_seconds(&m.header.stamp), m.torque);
                }
            }
            Some(Ok((m, _))) = suites.next() => {
                let here = pe_hybrid::suite::SuiteBlock::new(&p.rn.params().model, None);
                match crate::convert::suite_mismatch(&here, &m.data) {
                    Ok(d) => {
                        if let Some(d) = &d {
                            let msg = format!("the planner's model differs from the plant bridge's: {d}; executions are refused until they agree");
                            p.log.error(&msg);
                            p.diag.report(DiagnosticStatus::ERROR, &msg, &[], p.arm.map_or(0.0, |a| a.stamp));
                        }
                        p.mismatch = d;
                        p.suite_seen = true;
                        if let Some(safety) = serde_json::from_str::<pe_hybrid::suite::SuiteBlock>(&m.data).ok().and_then(|b| b.safety) {
                            p.safety = safety;
                        }
                    }
                    Err(e) => p.log.warn(&format!("unreadable suite block from the plant bridge: {e}")),
                }
            }
            Some(Ok((m, _))) = diags.next() => {
                let Some(status) = BridgeStatus::from_diagnostics(&m, &bridge_name) else { continue };
                let stopped = !status.applies_commands()
                    && p.bridge.as_ref().is_none_or(|b| b.applies_commands());
                p.bridge = Some(status.clone());
                if stopped {
                    let why = format!("the plant bridge stopped applying commands ({}: {})", status.mode, status.message);
                    let running = p.goal.is_some() || p.waiting.is_some() || !p.sent.is_empty();
                    p.abort_goal(&why);
                    p.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &why);
                    p.drop_solving(GoalEndStatus::Aborted, EndReason::Aborted, &why);
                    if running {
                        let params = p.rn.params();
                        p.release(&params).await;
                    }
                }
            }
            Some(Ok((m, _))) = js.next() => {
                let ok = m.position.first().is_some_and(|v| v.is_finite())
                    && m.velocity.first().is_some_and(|v| v.is_finite());
                if ok {
                    let a = ArmState {
                        stamp: to_seconds(&m.header.stamp),
                        theta: m.position[0],
                        theta_dot: m.velocity[0],
                        pam_torque: p.last_pam.map_or(0.0, |(t, _)| t),
                        // Unknown: the delivered torque decides (`measured_state`).
                        pam_pressure: p.last_pam.map_or(f64::NAN, |(_, pressure)| pressure),
                        received: Instant::now(),
                    };
                    p.arm = Some(a);
                    p.rest.push(a.stamp, a.theta);
                    if let Some(m) = &p.mpc {
                        m.thread.send(a.stamp, a.state(&m.model));
                    }
                    if let Some((_, e)) = p.goal.as_mut() {
                        e.joint_state(a.stamp, a.theta, a.theta_dot);
                    }
                    p.finish_goal_if_over(a.stamp);
                    if p.waiting.as_ref().is_some_and(|w| a.stamp - w.since > REST_WAIT) {
                        let why = format!("the arm did not come to rest within {REST_WAIT} s (it moves with no plan in force): nothing was planned");
                        p.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &why);
                    } else if p.waiting.is_some() && p.rest.at_rest() {
                        let params = p.rn.params();
                        if let Some(why) = p.cannot_execute(&params) {
                            p.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &format!("the arm came to rest, but {why}"));
                            continue;
                        }
                        let w = p.waiting.take().expect("checked");
                        p.log.info(&format!("goal {:?}: the arm is at rest, planning it", w.handle.goal_id()));
                        p.begin_goal(w.handle, w.request, w.mpc, &params);
                    }
                }
            }
            _ = feedback.tick() => {
                // Generous: a long solve keeps the loop from reading joint states meanwhile.
                let patience = (5.0 * p.rn.params().state_timeout).max(5.0);
                let lost = p.arm.is_none_or(|a| a.received.elapsed().as_secs_f64() > patience);
                if lost && p.goal.is_some() {
                    // No joint states: the controllers go safe by themselves; the goal ends.
                    let (h, e) = p.goal.take().expect("checked");
                    let why = format!("no joint state for {patience:.1} s: the arm's state is unknown (the controllers went safe)");
                    p.log.error(&format!("goal {:?} aborted: {why}", h.goal_id()));
                    let mut r = e.result();
                    r.success = false;
                    r.end_reason = EndReason::Aborted.into();
                    r.message = format!("{}; {why}", r.message);
                    send_result(&server, h, GoalEndStatus::Aborted, r, p.log.clone());
                } else if lost && p.solving.is_some() {
                    let why = format!("no joint state for {patience:.1} s: the arm's state is unknown");
                    p.drop_solving(GoalEndStatus::Aborted, EndReason::Aborted, &why);
                } else if lost && p.waiting.is_some() {
                    let why = format!("no joint state for {patience:.1} s: the arm's state is unknown, nothing was planned");
                    p.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &why);
                } else if let Some(w) = &p.waiting {
                    let f = ExecuteTaskFeedback {
                        phase: ExecutionPhase::WaitingForRest.into(),
                        time: p.arm.map_or(0.0, |a| a.stamp),
                        theta: p.arm.map_or(0.0, |a| a.theta),
                        ..Default::default()
                    };
                    if let Err(err) = server.publish_feedback(w.handle.clone(), f).await {
                        p.log.debug(&format!("feedback not published: {err:?}"));
                    }
                } else if let Some((h, e)) = &p.goal {
                    // ros2-client publishes feedback only for goals that are executing, not
                    // for one being canceled.
                    if e.ending() != Some(EndReason::Canceled) {
                        if let Err(err) = server.publish_feedback(h.clone(), e.feedback()).await {
                            p.log.debug(&format!("feedback not published: {err:?}"));
                        }
                    }
                }
            }
            r = server.receive_new_goal() => {
                let Ok(handle) = r else { continue };
                let gid = handle.goal_id();
                let Some(goal) = server.get_new_goal(handle.clone()) else { continue };
                let params = p.rn.params();
                let envelope = p.envelope(&params);
                let refusal = match interpret(&goal_request(&goal), &params, &envelope) {
                    Err(e) => Some(e),
                    Ok(_) if params.busy_goal == super::BusyGoal::Reject && (p.goal.is_some() || p.waiting.is_some() || p.solving.is_some()) => {
                        let busy = p.goal.as_ref().map(|(h, _)| format!("goal {:?}", h.goal_id()))
                            .or(p.waiting.as_ref().map(|w| format!("goal {:?}", w.handle.goal_id())))
                            .or(p.solving.as_ref().map(|s| s.who()));
                        Some(format!("{} is executing (parameter busy_goal = reject): cancel it first", busy.unwrap_or_default()))
                    }
                    Ok(_) => p.cannot_execute(&params),
                };
                if let Some(why) = refusal {
                    // ROS 2's goal response has no reason: it goes to the log (/rosout) and
                    // /diagnostics, naming the goal and the field.
                    let msg = format!("rejected goal {gid:?}: {why}");
                    p.log.warn(&msg);
                    p.diag.report(DiagnosticStatus::WARN, &msg, &[], p.arm.map_or(0.0, |a| a.stamp));
                    if let Err(e) = server.reject_goal(handle).await {
                        p.log.warn(&format!("could not reject goal {gid:?}: {e:?}"));
                    }
                    continue;
                }
                let request = interpret(&goal_request(&goal), &params, &envelope).expect("checked above");
                for field in ignored_fields(&goal_request(&goal)) {
                    p.log.info(&format!("goal {gid:?}: ignored {field}"));
                }
                let accepted = match server.accept_goal(handle).await {
                    Ok(a) => a,
                    Err(e) => { p.log.error(&format!("goal {gid:?}: could not accept it: {e:?}")); continue; }
                };
                let executing = match server.start_executing_goal(accepted).await {
                    Ok(x) => x,
                    Err(e) => { p.log.error(&format!("goal {gid:?}: could not start it: {e:?}")); continue; }
                };
                // A goal waiting for rest is replaced by this one.
                p.end_waiting(GoalEndStatus::Aborted, EndReason::Preempted, &format!("preempted by goal {gid:?} before the arm came to rest"));
                if p.moving_freely() {
                    // Not from a moving arm's stale state: bring it to rest, then plan.
                    p.log.info(&format!("goal {gid:?} waits for the arm to come to rest (at most {REST_WAIT} s)"));
                    let since = p.arm.map_or(0.0, |a| a.stamp);
                    p.waiting = Some(Waiting { handle: executing, request, mpc: goal.mpc, since });
                    p.bring_to_rest(&params, &mut js).await;
                    continue;
                }
                p.begin_goal(executing, request, goal.mpc, &params);
            }
            r = server.receive_cancel_request() => {
                let Ok(cancel) = r else { continue };
                let waiting = p.waiting.as_ref().map(|w| w.handle.goal_id()).filter(|id| cancel.contains_goal(id));
                let mine = p.goal.as_ref().map(|(h, _)| h.goal_id()).filter(|id| cancel.contains_goal(id));
                let solving = p.solving.as_ref().and_then(|s| match &s.asker { Asker::Goal(h) => Some(h.goal_id()), Asker::Service(..) => None }).filter(|id| cancel.contains_goal(id));
                let ids: Vec<_> = waiting.into_iter().chain(mine).chain(solving).collect();
                if let Err(e) = server.respond_to_cancel_requests(&cancel, ids.into_iter()).await {
                    p.log.warn(&format!("could not answer a cancel request: {e:?}"));
                }
                if waiting.is_some() {
                    p.end_waiting(GoalEndStatus::Canceled, EndReason::Canceled, "canceled before the arm came to rest: nothing was planned");
                }
                if solving.is_some() {
                    p.drop_solving(GoalEndStatus::Canceled, EndReason::Canceled, "canceled while its plan was being solved: nothing of it ran");
                }
                if mine.is_some() && p.goal.as_ref().is_some_and(|(_, e)| e.ending().is_none()) {
                    let params = p.rn.params();
                    if p.stop(EndReason::Canceled, &params, &mut js).await.is_err() {
                        // The cancel was accepted: the goal ends canceled, its plan running on
                        // to its own end (said by `stop`).
                        let t = p.arm.map_or(0.0, |a| a.stamp);
                        if let Some((_, x)) = p.goal.as_mut().filter(|(_, x)| x.ending().is_none()) {
                            x.cut(EndReason::Canceled, t, None);
                        }
                    }
                }
            }
            Some(r) = stops.next() => {
                let Ok((id, _)) = r else { continue };
                let params = p.rn.params();
                p.end_waiting(GoalEndStatus::Aborted, EndReason::Stopped, "stopped through ~/stop before the arm came to rest: nothing was planned");
                p.drop_solving(GoalEndStatus::Aborted, EndReason::Stopped, "stopped through ~/stop while its plan was being solved");
                let already = p.goal.as_ref().and_then(|(_, e)| e.ending());
                // Answered once the stop is taken, before its controlled end is solved: the
                // plan in force runs until that end takes over.
                let (reply, work) = match already {
                    Some(reason) => (TriggerResponse { success: true, message: format!("already ending ({reason})") }, None),
                    None => match p.take_stop(EndReason::Stopped, &params) {
                        Ok(t) => (TriggerResponse { success: true, message: t.answer }, t.work),
                        Err(e) => (TriggerResponse { success: false, message: e }, None),
                    },
                };
                if let Err(e) = stop_server.async_send_response(id, reply).await {
                    p.log.warn(&format!("could not answer ~/stop: {e:?}"));
                }
                let _ = p.finish_stop(work, EndReason::Stopped, &params, &mut js).await;
            }
            Some(r) = requests.next() => {
                let (id, req) = match r {
                    Ok(x) => x,
                    Err(e) => { p.log.warn(&format!("bad service request: {e:?}")); continue; }
                };
                p.serve_plan(id, req);
            }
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
