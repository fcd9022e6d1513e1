//! The solves that run off the planner's loop: an execution's plan (of a goal, or of `~/plan`
//! with `execute`) and a plan that is only returned; their results, and the replies and goal
//! results they lead to.

use super::*;

/// The results of the solves running off the loop, each with its job's number.
pub(super) type SolveResults = tokio::sync::mpsc::UnboundedReceiver<(u64, Result<Solved, String>)>;

/// Who waits for an execution's plan.
pub(super) enum Asker {
    /// An accepted goal of `~/execute_task`.
    Goal(ExecutingGoalHandle<ExecuteTaskGoal>),
    /// A `~/plan` request with `execute`.
    Service(RmwRequestId, PlanTrajectoryRequest),
}

/// An execution whose plan is being solved off the loop, and what was decided before.
pub(super) struct PendingExecution {
    pub(super) job: u64,
    pub(super) asker: Asker,
    pub(super) mpc: bool,
    /// When it would take over had the solve been instant, and whether a plan in force
    /// then is spliced (the new plan starts from where that one takes the arm).
    pub(super) t_guess: f64,
    pub(super) splice: bool,
    pub(super) swing: Option<(f64, f64, f64)>,
    pub(super) solver: Option<pe_hybrid::ilqg::Settings>,
}

impl Asker {
    /// Who waits, for the log and the replies.
    fn who(&self) -> String {
        match self {
            Asker::Goal(h) => format!("goal {:?}", h.goal_id()),
            Asker::Service(..) => "a ~/plan request".into(),
        }
    }
}

impl PendingExecution {
    pub(super) fn who(&self) -> String {
        self.asker.who()
    }
}

/// A plan that is not executed, being solved off the loop for `~/plan`.
pub(super) struct PendingPlan {
    pub(super) job: u64,
    pub(super) id: RmwRequestId,
    pub(super) req: PlanTrajectoryRequest,
}

impl Planner {
    /// Starts solving `request` from `x0` off the loop; its result comes back with the
    /// returned job number.
    pub(super) fn spawn_solve(
        &mut self,
        request: Request,
        x0: Option<State>,
        params: &PlannerParams,
    ) -> u64 {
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
    pub(super) fn start_execute(
        &mut self,
        request: Request,
        mpc: bool,
        asker: Asker,
        params: &PlannerParams,
    ) {
        let solver = match &request {
            Request::Plan(p) => Some(p.0.solver),
            Request::Excite(_) => None,
        };
        let t_guess = self.takeover_time(params);
        let splice = self.in_force(t_guess);
        let x0 = self.state_at(t_guess);
        let swing = swing_of(&request);
        let who = asker.who();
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
    pub(super) fn drop_solving(&mut self, status: GoalEndStatus, reason: EndReason, why: &str) {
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
    pub(super) async fn finish_execute(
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
    pub(super) async fn on_solved(&mut self, job: u64, result: Result<Solved, String>) {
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

    /// A goal's plan is solved and out (or could not be had): it is followed from its
    /// start, and the goal it takes over from ends then. If it failed, the goal running
    /// goes on.
    pub(super) fn goal_planned(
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
    pub(super) fn serve_plan(&mut self, id: RmwRequestId, req: PlanTrajectoryRequest) {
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
    pub(super) fn plan_reply(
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

    /// Plans `executing` off the loop; a goal it preempts ends once its plan is out, from
    /// its start (if the new one fails, the old one goes on).
    pub(super) fn begin_goal(
        &mut self,
        executing: ExecutingGoalHandle<ExecuteTaskGoal>,
        request: Request,
        mpc: bool,
        params: &PlannerParams,
    ) {
        self.start_execute(request, mpc, Asker::Goal(executing), params);
    }
}
