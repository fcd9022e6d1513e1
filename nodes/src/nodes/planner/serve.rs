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
use ros2_client::Publisher;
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

/// Solves `request` from `x0` off the executor.
async fn solve_off(
    request: Request,
    x0: Option<State>,
    params: &PlannerParams,
) -> Result<Solved, String> {
    let (model, phases) = (params.model, params.phases);
    tokio::task::spawn_blocking(move || solve(&request, x0, &model, &phases))
        .await
        .map_err(|e| format!("solver task failed: {e}"))?
}

/// Solves the controlled end of what `sent` runs at `t_s` (`None`: it is ending at rest by
/// itself).
async fn solve_stop(
    sent: &[Running],
    t_s: f64,
    arm: &ArmState,
    params: &PlannerParams,
) -> Result<Option<(HybridTrajectory, f64)>, String> {
    let preset = Preset::builtin(&params.swing_preset).map_err(|e| e.to_string())?;
    let base = preset
        .to_spec(&Overrides::default())
        .map_err(|e| e.to_string())?;
    let measured = if sent.is_empty() {
        arm.free_at(&params.model, t_s)
    } else {
        (arm.state(&params.model), arm.stamp)
    };
    let Some(spec) = stop_task(
        &sent.iter().map(|r| (&r.plan, r.swing)).collect::<Vec<_>>(),
        t_s,
        measured,
        &pe_hybrid::model::HybridDynamics::new(&params.model),
        base.weights,
        base.motor_limit,
        &params.phases,
    ) else {
        return Ok(None);
    };
    let (model, solver) = (params.model, preset.solver);
    let p = tokio::task::spawn_blocking(move || plan(&model, &spec, &solver, |_| {}))
        .await
        .map_err(|e| format!("solver task failed: {e}"))?
        .map_err(|e| format!("solver: {e}"))?;
    Ok(Some((trajectory_msg(&p, 0, Some(t_s)), p.metrics.solve_ms)))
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

    /// Solves and publishes an executed plan for `request`. While a plan runs, the new one
    /// takes over `execute_lead` after the latest joint state, from where the arm will be
    /// then; otherwise it starts `execute_lead` after the latest joint state once solved.
    async fn execute<S, X, E>(
        &mut self,
        request: Request,
        mpc: bool,
        params: &PlannerParams,
        js: &mut S,
    ) -> Result<(Solved, PlannedTrajectory), String>
    where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        let solver = match &request {
            Request::Plan(p) => Some(p.0.solver),
            Request::Excite(_) => None,
        };
        let t_guess = self.takeover_time(params);
        let splice = self.in_force(t_guess);
        let x0 = self.state_at(t_guess);
        let swing = swing_of(&request);
        let solved = solve_off(request, x0, params).await?;
        self.envelope(params)
            .check_plan(&solved.msg.theta, solved.msg.dt)?;
        let t_s = if splice {
            t_guess
        } else {
            self.catch_up(js);
            self.takeover_time(params)
        };
        let id = self.new_id();
        let mut msg = solved.msg.clone();
        msg.plan_id = id;
        msg.header = Header::at(to_time(t_s));
        let plan = planned_trajectory(&msg)?.ok_or("the plan has no start")?;
        self.out.publish(msg).await?;
        if splice {
            self.catch_up(js);
        }
        self.warn_if_late(id, t_s);
        self.remember(plan.clone(), swing);
        // A new execution ends the receding horizon of the one before (its last policy
        // runs until the new plan takes over).
        self.end_mpc("a new plan took over");
        if mpc {
            let (Some(p), Some(solver)) = (solved.plan.as_deref(), solver) else {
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
                run.stats.seconds.push(cycle);
                run.stats.iterations += iterations;
                run.stats.skipped += skipped;
                let reference = &run.reference[offset.min(run.reference.len() - 1)..];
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

    /// Ends whatever runs through a controlled end, for `reason`; the message says what.
    async fn stop<S, X, E>(
        &mut self,
        reason: &'static str,
        params: &PlannerParams,
        js: &mut S,
    ) -> Result<String, String>
    where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        let arm = self.arm.ok_or("no joint state from the arm yet")?;
        let t_s = self.takeover_time(params);
        let still = arm.theta.abs() < 0.05 && arm.theta_dot.abs() < 0.05;
        let active = self
            .sent
            .iter()
            .any(|r| !r.plan.finished(arm.stamp) || r.plan.span.hold_at_end);
        if !active && still && self.goal.is_none() {
            return Ok("nothing to stop: the arm hangs at rest".into());
        }
        // The stop is decided on the offline plan (an MPC's policies are not in `sent`: its
        // phases and task time are the plan's). While it is solved no policy goes out (this
        // loop is here), and the MPC ends before the controlled end does: a later policy
        // would replace it. An execution already in its controlled end keeps its MPC, which
        // runs on to the end.
        let stop = match solve_stop(&self.sent, t_s, &arm, params).await {
            Ok(s) => s,
            Err(e) => {
                // No controlled end: the plan in force runs on to its own end (or hold), and
                // the goal ends for `reason` then, never as completed.
                if let Some((_, g)) = self.goal.as_mut() {
                    g.cut(reason, t_s, None);
                    g.note(&format!("no controlled end could be planned ({e})"));
                }
                return Err(e);
            }
        };
        let what = match stop {
            None => {
                if let Some((_, e)) = self.goal.as_mut() {
                    e.cut(reason, t_s, None);
                }
                "the plan was already in its controlled end: it finishes at rest".to_string()
            }
            Some((mut msg, solve_ms)) => {
                self.end_mpc(reason);
                let id = self.new_id();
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
                format!(
                    "plan {id} brings the arm to rest from t = {t_s:.3} s ({secs:.1} s, solved in {solve_ms:.1} ms)"
                )
            }
        };
        self.log.info(&format!("{reason}: {what}"));
        Ok(what)
    }

    /// A goal has been accepted and is executing: plan it and follow it.
    async fn start_goal<S, X, E>(
        &mut self,
        handle: ExecutingGoalHandle<ExecuteTaskGoal>,
        request: Request,
        mpc: bool,
        params: &PlannerParams,
        js: &mut S,
    ) where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        match self.execute(request, mpc, params, js).await {
            Ok((solved, plan)) => {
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
                    "goal {:?}: {}, executing at t = {t_s:.3} s",
                    handle.goal_id(),
                    report.message
                ));
                let mut msg = solved.msg;
                msg.plan_id = plan.plan_id;
                msg.header = Header::at(to_time(t_s));
                self.goal = Some((handle, Execution::new(plan, &msg, report)));
            }
            Err(e) => {
                self.log
                    .warn(&format!("goal {:?} aborted: {e}", handle.goal_id()));
                send_result(
                    &self.server,
                    handle,
                    GoalEndStatus::Aborted,
                    Execution::aborted(e),
                    self.log.clone(),
                );
            }
        }
    }

    /// Answers `~/plan`.
    async fn serve_plan<S, X, E>(
        &mut self,
        req: &PlanTrajectoryRequest,
        js: &mut S,
    ) -> PlanTrajectoryResponse
    where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        let params = self.rn.params();
        let stamp = self.arm.map_or(0.0, |a| a.stamp);
        let request = match interpret(req, &params, &self.envelope(&params)) {
            Ok(r) => r,
            Err(message) => {
                self.log.warn(&format!("rejected request: {message}"));
                self.diag.report(
                    DiagnosticStatus::WARN,
                    &format!("rejected request: {message}"),
                    &[],
                    stamp,
                );
                return failure(message);
            }
        };
        let outcome = if req.execute {
            if let Some((h, _)) = &self.goal {
                let message = format!(
                    "cannot execute: goal {:?} of ~/execute_task is executing (cancel it, or call ~/stop)",
                    h.goal_id()
                );
                self.log.warn(&message);
                return failure(message);
            }
            if let Some(message) = self.cannot_execute(&params) {
                self.log.warn(&message);
                return failure(message);
            }
            if self.moving_freely() {
                let message = "cannot execute: the arm is moving with no plan in force; call \
                               again once it has come to rest (an action goal waits for it)"
                    .to_string();
                self.log.warn(&message);
                return failure(message);
            }
            self.execute(request, req.mpc, &params, js)
                .await
                .map(|(solved, plan)| (solved, plan.plan_id, Some(plan.start)))
        } else {
            let envelope = self.envelope(&params);
            match solve_off(request, None, &params).await.and_then(|solved| {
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
            }
        };
        match outcome {
            Err(e) => failure(e),
            Ok((p, id, start)) => {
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
                self.diag.report(
                    if p.converged {
                        DiagnosticStatus::OK
                    } else {
                        DiagnosticStatus::WARN
                    },
                    if p.converged {
                        "last plan converged"
                    } else {
                        "last plan did not converge"
                    },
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
        match solve_stop(&[], t_s, &arm, params).await {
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

    /// Plans and starts `executing`; a goal it preempts ends once its plan is out, from its
    /// start (if the new one fails, the old one goes on).
    async fn begin_goal<S, X, E>(
        &mut self,
        executing: ExecutingGoalHandle<ExecuteTaskGoal>,
        request: Request,
        mpc: bool,
        params: &PlannerParams,
        js: &mut S,
    ) where
        S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin,
    {
        let gid = executing.goal_id();
        let old = self.goal.take();
        self.start_goal(executing, request, mpc, params, js).await;
        match (old, self.goal.as_ref().map(|(_, e)| e.plan.start)) {
            (Some((h, mut e)), Some(t_s)) => {
                let status = match e.ending() {
                    // Already ending (canceled, stopped): it keeps its reason.
                    Some(end_reason::CANCELED) => GoalEndStatus::Canceled,
                    Some(_) => GoalEndStatus::Aborted,
                    None => {
                        e.cut(end_reason::PREEMPTED, t_s, None);
                        GoalEndStatus::Aborted
                    }
                };
                self.log
                    .info(&format!("goal {:?} preempted by goal {gid:?}", h.goal_id()));
                send_result(&self.server, h, status, e.result(), self.log.clone());
            }
            (Some(old), None) => self.goal = Some(old),
            (None, _) => {}
        }
    }

    /// Ends the goal waiting for rest, if any, for `why`, with `status`.
    fn end_waiting(&mut self, status: GoalEndStatus, reason: &str, why: &str) {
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
            e.cut(end_reason::ABORTED, t, None);
        }
        e.note(why);
        self.log
            .error(&format!("goal {:?} aborted: {why}", h.goal_id()));
        let mut r = e.result();
        r.success = false;
        r.end_reason = end_reason::ABORTED.into();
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
            Some(end_reason::CANCELED) => GoalEndStatus::Canceled,
            Some(_) => GoalEndStatus::Aborted,
        };
        if e.ending() != Some(end_reason::CANCELED) {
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
            out = next_mpc(&mut mpc_rx) => match out {
                Some((id, o)) => {
                    if p.on_mpc(id, o).await {
                        let params = p.rn.params();
                        if let Err(e) = p.stop(end_reason::ABORTED, &params, &mut js).await {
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
                    p.end_waiting(GoalEndStatus::Aborted, end_reason::ABORTED, &why);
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
                        p.end_waiting(GoalEndStatus::Aborted, end_reason::ABORTED, &why);
                    } else if p.waiting.is_some() && p.rest.at_rest() {
                        let params = p.rn.params();
                        if let Some(why) = p.cannot_execute(&params) {
                            p.end_waiting(GoalEndStatus::Aborted, end_reason::ABORTED, &format!("the arm came to rest, but {why}"));
                            continue;
                        }
                        let w = p.waiting.take().expect("checked");
                        p.log.info(&format!("goal {:?}: the arm is at rest, planning it", w.handle.goal_id()));
                        p.begin_goal(w.handle, w.request, w.mpc, &params, &mut js).await;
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
                    r.end_reason = end_reason::ABORTED.into();
                    r.message = format!("{}; {why}", r.message);
                    send_result(&server, h, GoalEndStatus::Aborted, r, p.log.clone());
                } else if lost && p.waiting.is_some() {
                    let why = format!("no joint state for {patience:.1} s: the arm's state is unknown, nothing was planned");
                    p.end_waiting(GoalEndStatus::Aborted, end_reason::ABORTED, &why);
                } else if let Some(w) = &p.waiting {
                    let f = ExecuteTaskFeedback {
                        phase: "waiting_for_rest".into(),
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
                    if e.ending() != Some(end_reason::CANCELED) {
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
                    Ok(_) if params.busy_goal == "reject" && (p.goal.is_some() || p.waiting.is_some()) => {
                        let busy = p.goal.as_ref().map(|(h, _)| h.goal_id()).or(p.waiting.as_ref().map(|w| w.handle.goal_id()));
                        Some(format!("goal {busy:?} is executing (parameter busy_goal = reject): cancel it first"))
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
                p.end_waiting(GoalEndStatus::Aborted, end_reason::PREEMPTED, &format!("preempted by goal {gid:?} before the arm came to rest"));
                if p.moving_freely() {
                    // Not from a moving arm's stale state: bring it to rest, then plan.
                    p.log.info(&format!("goal {gid:?} waits for the arm to come to rest (at most {REST_WAIT} s)"));
                    let since = p.arm.map_or(0.0, |a| a.stamp);
                    p.waiting = Some(Waiting { handle: executing, request, mpc: goal.mpc, since });
                    p.bring_to_rest(&params, &mut js).await;
                    continue;
                }
                p.begin_goal(executing, request, goal.mpc, &params, &mut js).await;
            }
            r = server.receive_cancel_request() => {
                let Ok(cancel) = r else { continue };
                let waiting = p.waiting.as_ref().map(|w| w.handle.goal_id()).filter(|id| cancel.contains_goal(id));
                let mine = p.goal.as_ref().map(|(h, _)| h.goal_id()).filter(|id| cancel.contains_goal(id));
                let ids: Vec<_> = waiting.into_iter().chain(mine).collect();
                if let Err(e) = server.respond_to_cancel_requests(&cancel, ids.into_iter()).await {
                    p.log.warn(&format!("could not answer a cancel request: {e:?}"));
                }
                if waiting.is_some() {
                    p.end_waiting(GoalEndStatus::Canceled, end_reason::CANCELED, "canceled before the arm came to rest: nothing was planned");
                }
                if mine.is_some() && p.goal.as_ref().is_some_and(|(_, e)| e.ending().is_none()) {
                    let params = p.rn.params();
                    if let Err(e) = p.stop(end_reason::CANCELED, &params, &mut js).await {
                        // The cancel was accepted: the goal ends canceled, its plan running on
                        // to its own end.
                        p.log.error(&format!("cancel: no controlled end ({e}); the plan runs on to its end"));
                        let t = p.arm.map_or(0.0, |a| a.stamp);
                        if let Some((_, x)) = p.goal.as_mut() {
                            x.cut(end_reason::CANCELED, t, None);
                        }
                    }
                }
            }
            Some(r) = stops.next() => {
                let Ok((id, _)) = r else { continue };
                let params = p.rn.params();
                p.end_waiting(GoalEndStatus::Aborted, end_reason::STOPPED, "stopped through ~/stop before the arm came to rest: nothing was planned");
                let already = p.goal.as_ref().and_then(|(_, e)| e.ending());
                let reply = match already {
                    Some(reason) => TriggerResponse { success: true, message: format!("already ending ({reason})") },
                    None => match p.stop(end_reason::STOPPED, &params, &mut js).await {
                        Ok(m) => TriggerResponse { success: true, message: m },
                        Err(e) => TriggerResponse { success: false, message: e },
                    },
                };
                if let Err(e) = stop_server.async_send_response(id, reply).await {
                    p.log.warn(&format!("could not answer ~/stop: {e:?}"));
                }
            }
            Some(r) = requests.next() => {
                let (id, req) = match r {
                    Ok(x) => x,
                    Err(e) => { p.log.warn(&format!("bad service request: {e:?}")); continue; }
                };
                let reply = p.serve_plan(&req, &mut js).await;
                if let Err(e) = plan_server.async_send_response(id, reply).await {
                    p.log.warn(&format!("could not send the reply: {e:?}"));
                }
            }
        }
    }
    p.end_mpc("shutting down");
    p.log.info("shutting down");
    Ok(())
}
