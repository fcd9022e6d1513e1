//! The planner's loop, event by event: what each arriving message, request or tick does.

use super::*;

/// The joint states' stream, read again after a publication (see `catch_up`).
pub(super) trait JointStates<X, E>:
    futures::Stream<Item = Result<(JointState, X), E>> + Unpin
{
}

impl<S, X, E> JointStates<X, E> for S where
    S: futures::Stream<Item = Result<(JointState, X), E>> + Unpin
{
}

impl Planner {
    /// An MPC thread's output; a failed cycle ends the execution through a controlled end.
    pub(super) async fn on_mpc_output<X, E>(
        &mut self,
        id: u64,
        out: MpcOutput,
        js: &mut impl JointStates<X, E>,
    ) {
        if self.on_mpc(id, out).await {
            let params = self.rn.params();
            if let Err(e) = self.stop(EndReason::Aborted, &params, js).await {
                self.log.error(&format!(
                    "no controlled end after the failed MPC cycle ({e})"
                ));
            }
            self.end_mpc("a cycle failed");
        }
    }

    /// The load cell's reading.
    pub(super) fn on_pam_state(&mut self, m: &PamState) {
        if m.torque.is_finite() {
            self.last_pam = Some((m.torque, m.pressure));
            if let Some((_, e)) = self.goal.as_mut() {
                e.pam(to_seconds(&m.header.stamp), m.torque);
            }
        }
    }

    /// A motor command (for the goal's PAM share).
    pub(super) fn on_motor_command(&mut self, m: &MotorCommand) {
        if let Some((_, e)) = self.goal.as_mut() {
            e.motor(m.plan_id, to_seconds(&m.header.stamp), m.torque);
        }
    }

    /// The plant bridge's suite block: its model (executions are refused while it differs)
    /// and its safety limits.
    pub(super) fn on_suite(&mut self, data: &str) {
        let here = pe_hybrid::suite::SuiteBlock::new(&self.rn.params().model, None);
        match crate::convert::suite_mismatch(&here, data) {
            Ok(d) => {
                if let Some(d) = &d {
                    self.report_error(&format!("the planner's model differs from the plant bridge's: {d}; executions are refused until they agree"));
                }
                self.mismatch = d;
                self.suite_seen = true;
                if let Some(safety) = serde_json::from_str::<pe_hybrid::suite::SuiteBlock>(data)
                    .ok()
                    .and_then(|b| b.safety)
                {
                    self.safety = safety;
                }
            }
            Err(e) => self.log.warn(&format!(
                "unreadable suite block from the plant bridge: {e}"
            )),
        }
    }

    /// The plant bridge's status: once it stops applying commands, whatever runs ends.
    pub(super) async fn on_bridge_status(&mut self, status: BridgeStatus) {
        let stopped =
            !status.applies_commands() && self.bridge.as_ref().is_none_or(|b| b.applies_commands());
        self.bridge = Some(status.clone());
        if !stopped {
            return;
        }
        let why = format!(
            "the plant bridge stopped applying commands ({}: {})",
            status.mode, status.message
        );
        let running = self.goal.is_some() || self.waiting.is_some() || !self.sent.is_empty();
        self.abort_goal(&why);
        self.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &why);
        self.drop_solving(GoalEndStatus::Aborted, EndReason::Aborted, &why);
        if running {
            let params = self.rn.params();
            self.release(&params).await;
        }
    }

    /// A joint state: the arm's state for plans, the MPC and the goal; a goal waiting for
    /// rest is planned once the arm is there.
    pub(super) fn on_joint_state(&mut self, m: &JointState) {
        let Some((theta, theta_dot)) = crate::convert::joint_sample(m, &self.joint) else {
            return;
        };
        let a = ArmState {
            stamp: to_seconds(&m.header.stamp),
            theta,
            theta_dot,
            pam_torque: self.last_pam.map_or(0.0, |(t, _)| t),
            // Unknown: the delivered torque decides (`measured_state`).
            pam_pressure: self.last_pam.map_or(f64::NAN, |(_, pressure)| pressure),
            received: Instant::now(),
        };
        self.arm = Some(a);
        self.rest.push(a.stamp, a.theta);
        if let Some(m) = &self.mpc {
            m.thread.send(a.stamp, a.state(&m.model));
        }
        if let Some((_, e)) = self.goal.as_mut() {
            e.joint_state(a.stamp, a.theta, a.theta_dot);
        }
        self.finish_goal_if_over(a.stamp);
        if self
            .waiting
            .as_ref()
            .is_some_and(|w| a.stamp - w.since > REST_WAIT)
        {
            let why = format!("the arm did not come to rest within {REST_WAIT} s (it moves with no plan in force): nothing was planned");
            self.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &why);
        } else if self.waiting.is_some() && self.rest.at_rest() {
            let params = self.rn.params();
            if let Some(why) = self.cannot_execute(&params) {
                let why = format!("the arm came to rest, but {why}");
                return self.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &why);
            }
            let w = self.waiting.take().expect("checked");
            self.log.info(&format!(
                "goal {:?}: the arm is at rest, planning it",
                w.handle.goal_id()
            ));
            self.begin_goal(w.handle, w.request, w.mpc, &params);
        }
    }

    /// The feedback timer: the goal's feedback, or its end when the joint states stopped.
    pub(super) async fn on_feedback_tick(&mut self) {
        // Generous: a loaded machine can hold joint states back for a while.
        let patience = (5.0 * self.rn.params().state_timeout).max(5.0);
        let lost = self
            .arm
            .is_none_or(|a| a.received.elapsed().as_secs_f64() > patience);
        if lost && self.goal.is_some() {
            // No joint states: the controllers go safe by themselves; the goal ends.
            let (h, e) = self.goal.take().expect("checked");
            let why = format!("no joint state for {patience:.1} s: the arm's state is unknown (the controllers went safe)");
            self.log
                .error(&format!("goal {:?} aborted: {why}", h.goal_id()));
            let mut r = e.result();
            r.success = false;
            r.end_reason = EndReason::Aborted.into();
            r.message = format!("{}; {why}", r.message);
            send_result(&self.server, h, GoalEndStatus::Aborted, r, self.log.clone());
        } else if lost && self.solving.is_some() {
            let why = format!("no joint state for {patience:.1} s: the arm's state is unknown");
            self.drop_solving(GoalEndStatus::Aborted, EndReason::Aborted, &why);
        } else if lost && self.waiting.is_some() {
            let why = format!("no joint state for {patience:.1} s: the arm's state is unknown, nothing was planned");
            self.end_waiting(GoalEndStatus::Aborted, EndReason::Aborted, &why);
        } else if let Some(w) = &self.waiting {
            let f = ExecuteTaskFeedback {
                phase: ExecutionPhase::WaitingForRest.into(),
                time: self.arm.map_or(0.0, |a| a.stamp),
                theta: self.arm.map_or(0.0, |a| a.theta),
                ..Default::default()
            };
            if let Err(err) = self.server.publish_feedback(w.handle.clone(), f).await {
                self.log.debug(&format!("feedback not published: {err:?}"));
            }
        } else if let Some((h, e)) = &self.goal {
            // ros2-client publishes feedback only for goals that are executing, not for one
            // being canceled.
            if e.ending() != Some(EndReason::Canceled) {
                if let Err(err) = self.server.publish_feedback(h.clone(), e.feedback()).await {
                    self.log.debug(&format!("feedback not published: {err:?}"));
                }
            }
        }
    }

    /// Why a new goal is refused, if it is (the goal response has no reason: it goes to the
    /// log and `/diagnostics`).
    fn refusal(&self, goal: &ExecuteTaskGoal, params: &PlannerParams) -> Option<String> {
        let envelope = self.envelope(params);
        match interpret(&goal_request(goal), params, &envelope) {
            Err(e) => Some(e),
            Ok(_)
                if params.busy_goal == super::super::BusyGoal::Reject
                    && (self.goal.is_some()
                        || self.waiting.is_some()
                        || self.solving.is_some()) =>
            {
                let busy = self
                    .goal
                    .as_ref()
                    .map(|(h, _)| format!("goal {:?}", h.goal_id()))
                    .or(self
                        .waiting
                        .as_ref()
                        .map(|w| format!("goal {:?}", w.handle.goal_id())))
                    .or(self.solving.as_ref().map(|s| s.who()));
                Some(format!(
                    "{} is executing (parameter busy_goal = reject): cancel it first",
                    busy.unwrap_or_default()
                ))
            }
            Ok(_) => self.cannot_execute(params),
        }
    }

    /// A new goal: refused, or accepted and planned (after the arm has come to rest, when
    /// it moves with no plan in force).
    pub(super) async fn on_new_goal<X, E>(
        &mut self,
        handle: ros2_client::action::NewGoalHandle<ExecuteTaskGoal>,
        js: &mut impl JointStates<X, E>,
    ) {
        let gid = handle.goal_id();
        let server = Arc::clone(&self.server);
        let Some(goal) = server.get_new_goal(handle.clone()) else {
            return;
        };
        let params = self.rn.params();
        if let Some(why) = self.refusal(&goal, &params) {
            let msg = format!("rejected goal {gid:?}: {why}");
            self.log.warn(&msg);
            let t = self.arm.map_or(0.0, |a| a.stamp);
            self.diag.report(DiagnosticStatus::WARN, &msg, &[], t);
            if let Err(e) = server.reject_goal(handle).await {
                self.log
                    .warn(&format!("could not reject goal {gid:?}: {e:?}"));
            }
            return;
        }
        let envelope = self.envelope(&params);
        let request =
            interpret(&goal_request(&goal), &params, &envelope).expect("checked by refusal");
        for field in ignored_fields(&goal_request(&goal)) {
            self.log.info(&format!("goal {gid:?}: ignored {field}"));
        }
        let executing = match server.accept_goal(handle).await {
            Ok(a) => server.start_executing_goal(a).await,
            Err(e) => Err(e),
        };
        let executing = match executing {
            Ok(x) => x,
            Err(e) => {
                return self.log.error(&format!(
                    "goal {gid:?}: could not accept and start it: {e:?}"
                ))
            }
        };
        // A goal waiting for rest is replaced by this one.
        let why = format!("preempted by goal {gid:?} before the arm came to rest");
        self.end_waiting(GoalEndStatus::Aborted, EndReason::Preempted, &why);
        if self.moving_freely() {
            // Not from a moving arm's stale state: bring it to rest, then plan.
            self.log.info(&format!(
                "goal {gid:?} waits for the arm to come to rest (at most {REST_WAIT} s)"
            ));
            let since = self.arm.map_or(0.0, |a| a.stamp);
            self.waiting = Some(Waiting {
                handle: executing,
                request,
                mpc: goal.mpc,
                since,
            });
            return self.bring_to_rest(&params, js).await;
        }
        self.begin_goal(executing, request, goal.mpc, &params);
    }

    /// A cancel request: answered at once; a goal that runs ends through a controlled end.
    pub(super) async fn on_cancel<X, E>(
        &mut self,
        cancel: ros2_client::action::CancelHandle,
        js: &mut impl JointStates<X, E>,
    ) {
        let asked =
            |id: Option<ros2_client::action_msgs::GoalId>| id.filter(|id| cancel.contains_goal(id));
        let waiting = asked(self.waiting.as_ref().map(|w| w.handle.goal_id()));
        let mine = asked(self.goal.as_ref().map(|(h, _)| h.goal_id()));
        let solving = asked(self.solving.as_ref().and_then(|s| match &s.asker {
            Asker::Goal(h) => Some(h.goal_id()),
            Asker::Service(..) => None,
        }));
        let ids: Vec<_> = waiting.into_iter().chain(mine).chain(solving).collect();
        if let Err(e) = self
            .server
            .respond_to_cancel_requests(&cancel, ids.into_iter())
            .await
        {
            self.log
                .warn(&format!("could not answer a cancel request: {e:?}"));
        }
        if waiting.is_some() {
            let why = "canceled before the arm came to rest: nothing was planned";
            self.end_waiting(GoalEndStatus::Canceled, EndReason::Canceled, why);
        }
        if solving.is_some() {
            let why = "canceled while its plan was being solved: nothing of it ran";
            self.drop_solving(GoalEndStatus::Canceled, EndReason::Canceled, why);
        }
        if mine.is_some()
            && self
                .goal
                .as_ref()
                .is_some_and(|(_, e)| e.ending().is_none())
        {
            let params = self.rn.params();
            if self.stop(EndReason::Canceled, &params, js).await.is_err() {
                // The cancel was accepted: the goal ends canceled, its plan running on to
                // its own end (said by `stop`).
                let t = self.arm.map_or(0.0, |a| a.stamp);
                if let Some((_, x)) = self.goal.as_mut().filter(|(_, x)| x.ending().is_none()) {
                    x.cut(EndReason::Canceled, t, None);
                }
            }
        }
    }

    /// `~/stop`: answered once the stop is taken, before its controlled end is solved (the
    /// plan in force runs until that end takes over).
    pub(super) async fn on_stop<X, E>(
        &mut self,
        id: RmwRequestId,
        stop_server: &ros2_client::Server<TriggerRequest, TriggerResponse>,
        js: &mut impl JointStates<X, E>,
    ) {
        let params = self.rn.params();
        let why = "stopped through ~/stop before the arm came to rest: nothing was planned";
        self.end_waiting(GoalEndStatus::Aborted, EndReason::Stopped, why);
        let why = "stopped through ~/stop while its plan was being solved";
        self.drop_solving(GoalEndStatus::Aborted, EndReason::Stopped, why);
        let already = self.goal.as_ref().and_then(|(_, e)| e.ending());
        let (reply, work) = match already {
            Some(reason) => (
                TriggerResponse {
                    success: true,
                    message: format!("already ending ({reason})"),
                },
                None,
            ),
            None => match self.take_stop(EndReason::Stopped, &params) {
                Ok(t) => (
                    TriggerResponse {
                        success: true,
                        message: t.answer,
                    },
                    t.work,
                ),
                Err(e) => (
                    TriggerResponse {
                        success: false,
                        message: e,
                    },
                    None,
                ),
            },
        };
        if let Err(e) = stop_server.async_send_response(id, reply).await {
            self.log.warn(&format!("could not answer ~/stop: {e:?}"));
        }
        let _ = self
            .finish_stop(work, EndReason::Stopped, &params, js)
            .await;
    }
}
