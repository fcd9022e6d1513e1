//! Ending what runs: `~/stop`, a cancel, a failed MPC cycle or the bridge stopping bring the
//! arm to rest through a controlled end (docs/model.md §13), decided at once and solved after.

use super::*;

/// The controlled end of what `sent` runs at `t_s`, as a task to solve (`None`: it is
/// ending at rest by itself).
pub(super) fn stop_spec(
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
pub(super) struct StopWork {
    pub(super) spec: pe_hybrid::task::TaskSpec,
    pub(super) solver: pe_hybrid::ilqg::Settings,
    /// When it takes over.
    pub(super) t_s: f64,
}

impl StopWork {
    /// Solves it off the executor: its trajectory message (starting at `t_s`, plan id 0) and
    /// the solve's time [ms].
    pub(super) async fn solve(
        self,
        params: &PlannerParams,
    ) -> Result<(HybridTrajectory, f64), String> {
        let (model, spec, solver, t_s) = (params.model, self.spec, self.solver, self.t_s);
        let p = tokio::task::spawn_blocking(move || plan(&model, &spec, &solver, |_| {}))
            .await
            .map_err(|e| format!("solver task failed: {e}"))?
            .map_err(|e| format!("solver: {e}"))?;
        Ok((trajectory_msg(&p, 0, Some(t_s)), p.metrics.solve_ms))
    }
}

/// What a stop decided at once: its answer, and the controlled end still to solve.
pub(super) struct StopTaken {
    pub(super) answer: String,
    pub(super) work: Option<(u64, StopWork)>,
}

impl Planner {
    /// Ends whatever runs through a controlled end, for `reason`: decided at once (the
    /// answer says what happens), then its controlled end solved and published.
    pub(super) async fn stop<S, X, E>(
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
    pub(super) fn take_stop(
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
    pub(super) fn no_controlled_end(&mut self, reason: EndReason, t_s: f64, e: String) -> String {
        if let Some((_, g)) = self.goal.as_mut() {
            g.cut(reason, t_s, None);
            g.note(&format!("no controlled end could be planned ({e})"));
        }
        self.report_error(&format!("{reason}: no controlled end could be planned ({e}); the plan in force runs on to its end"));
        e
    }

    /// Solves and publishes the controlled end a stop decided.
    pub(super) async fn finish_stop<S, X, E>(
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

    /// Sends the controllers a plan that ends at once, so that they drop what they follow
    /// (the bridge stopped applying commands: when it is activated again, no plan of before
    /// may act on an arm that has moved since).
    pub(super) async fn release(&mut self, params: &PlannerParams) {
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
    pub(super) async fn bring_to_rest<S, X, E>(&mut self, params: &PlannerParams, js: &mut S)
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
}
