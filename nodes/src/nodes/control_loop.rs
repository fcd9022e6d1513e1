//! The loop both controllers share: follow the latest executable plan from
//! `planner/trajectory` (a new one takes over at its own start, [`PlanFollower`]), answer every joint state with one command stamped like it, go safe
//! (and say so on `/diagnostics`) when the joint states stop, and reject bad input.

use super::bridge_status::{self, BridgeStatus};
use super::{shutdown_signal, NodeError};
use crate::convert::planned_trajectory;
use crate::ros::params::NodeParams;
use crate::ros::time::to_seconds;
use crate::ros::{qos, RosNode};
use crate::topics;
use futures::StreamExt;
use pe_hybrid::control::{PlanFollower, PlannedTrajectory, Switch};
use pe_hybrid::suite::SuiteBlock;
use pe_hybrid_msgs::*;
use serde::Serialize;
use std::time::{Duration, Instant};

/// One measured sample of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSample {
    /// Plant time [s].
    pub t: f64,
    pub theta: f64,
    pub theta_dot: f64,
    /// The load cell's PAM torque of this step (or the one before), if it has arrived.
    pub pam_torque: Option<f64>,
}

/// A controller's law.
pub trait ControlLaw {
    type Msg: Serialize + RosType + Send + std::fmt::Debug + 'static;
    type Params: ControllerParams;
    /// What a command says about itself: compared step to step, formatted for
    /// `/diagnostics` only when it changes (and once a second).
    type Status: Copy + PartialEq + std::fmt::Display;
    /// The diagnostic level of a status.
    fn level(status: &Self::Status) -> u8;
    /// The values reported with a status (formatted only when reported).
    fn values(msg: &Self::Msg) -> Vec<(&'static str, String)>;
    /// New parameters (set at run time), from the next command on; the law's state (the PI
    /// integral, the LQR's hold) is kept.
    fn reconfigure(&mut self, params: &Self::Params) -> Result<(), String>;
    /// A new plan starts.
    fn new_plan(&mut self, plan: &PlannedTrajectory);
    /// The command answering `sample` (`plan` is the one being followed, if any).
    fn command(
        &mut self,
        header: Header,
        sample: &ArmSample,
        plan: Option<&PlannedTrajectory>,
    ) -> (Self::Msg, Self::Status);
    /// The safe command.
    fn safe(&mut self, header: Header) -> Self::Msg;
    /// Whether this law publishes `~/controller_state`.
    const CONTROLLER_STATE: bool = false;
    /// `~/controller_state` of a step (joint_trajectory_controller's layout), while a plan
    /// has a step.
    fn controller_state(
        &self,
        _sample: &ArmSample,
        _plan: Option<&PlannedTrajectory>,
        _cmd: &Self::Msg,
    ) -> Option<JointTrajectoryControllerState> {
        None
    }
}

/// `~/controller_state` every this many control steps (50 Hz at 250 Hz).
const CONTROLLER_STATE_EVERY: u64 = 5;

/// Checks the timing parameters every controller has: the period is the model's `dt`.
pub fn validate_timing(period: f64, stale_periods: u32, dt: f64) -> Result<(), String> {
    if !(period.is_finite() && period > 0.0 && period <= 1.0) {
        return Err(format!("parameter `period` = {period} must be in (0, 1] s"));
    }
    if (period - dt).abs() > 1e-12 {
        return Err(format!(
            "parameters `period` = {period} and `model.dt` = {dt} disagree: the controllers run at the model's rate"
        ));
    }
    if stale_periods == 0 {
        return Err("parameter `stale_periods` = 0 must be >= 1".into());
    }
    Ok(())
}

/// Common controller parameters (flattened into each node's).
pub trait ControllerParams: NodeParams {
    /// Control period [s].
    fn period(&self) -> f64;
    /// Joint states missing for this many periods: go safe.
    fn stale_periods(&self) -> u32;
    /// What this node must share with the rest of the suite.
    fn suite(&self) -> SuiteBlock;
}

/// Runs a controller node until SIGINT/SIGTERM.
pub async fn run<L: ControlLaw>(
    mut rn: RosNode<L::Params>,
    command_topic: &str,
    make_law: impl Fn(&L::Params) -> Result<L, String>,
) -> Result<(), NodeError> {
    let cfg = |e: String| NodeError::Config(e);
    let mut law = make_law(&rn.params()).map_err(cfg)?;
    let traj_sub = rn
        .subscription::<HybridTrajectory>(topics::PLANNER_TRAJECTORY, qos::plans())
        .map_err(cfg)?;
    let js_sub = rn
        .subscription::<JointState>(topics::JOINT_STATES, qos::reliable(10))
        .map_err(cfg)?;
    let pam_sub = rn
        .subscription::<PamState>(topics::PAM_STATE, qos::reliable(10))
        .map_err(cfg)?;
    let cmd_pub = rn
        .publisher::<L::Msg>(command_topic, qos::stream())
        .map_err(cfg)?;
    let suite_sub = rn
        .subscription::<StringMsg>(topics::SUITE, qos::latched())
        .map_err(cfg)?;
    let (diag_sub, bridge_name) = bridge_status::subscribe(&mut rn).map_err(cfg)?;
    let state_pub = if L::CONTROLLER_STATE {
        Some(
            rn.publisher::<JointTrajectoryControllerState>("~/controller_state", qos::reliable(10))
                .map_err(cfg)?,
        )
    } else {
        None
    };
    let mut steps: u64 = 0;
    let mut diag = rn.diagnostics().map_err(cfg)?;
    rn.spin().map_err(cfg)?;
    let log = rn.logger.clone();
    log.info(&format!(
        "publishing {}",
        rn.names.resolve(command_topic).unwrap_or_default()
    ));

    let mut trajs = Box::pin(traj_sub.async_stream());
    let mut states = Box::pin(js_sub.async_stream());
    let mut pams = Box::pin(pam_sub.async_stream());
    let mut suites = Box::pin(suite_sub.async_stream());
    let mut diags = Box::pin(diag_sub.async_stream());
    // Whether the plant bridge applies commands, as far as its diagnostics tell.
    let mut bridge_applies = true;
    // While the suite block differs from the plant bridge's: its diagnostic (and only safe
    // commands are sent).
    let mut mismatch: Option<String> = None;
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let (mut published, mut failed) = (0u64, 0u64);
    let mut params = rn.params();
    let mut watch = rn.param_watch();
    let mut last_status: Option<(L::Status, Instant)> = None;
    let mut watchdog = tokio::time::interval(Duration::from_secs_f64(params.period()));
    watchdog.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);

    // The plan followed, and one that takes over at its start (a controlled end, a
    // preempting goal): until then the running one goes on.
    let mut follower = PlanFollower::new();
    let mut last_pam: Option<(i64, f64)> = None;
    let mut last_state: Option<(Instant, Header, f64)> = None;
    let mut stale = false;
    let mut last_plan_id = 0;
    // The start of the newest policy of `last_plan_id` (an MPC sends one a cycle).
    let mut last_policy_start = f64::NEG_INFINITY;
    // A plan taken before any joint state: checked against the first one's time.
    let mut plan_unchecked = false;
    loop {
        tokio::select! {
            // Biased: a step's PAM state is taken before its joint state when both are ready.
            biased;
            _ = &mut shutdown => break,
            Some(Ok((m, _))) = pams.next() => {
                if m.torque.is_finite() {
                    last_pam = Some((m.header.stamp.to_nanos(), m.torque));
                }
            }
            Some(Ok((m, _))) = suites.next() => {
                match crate::convert::suite_mismatch(&params.suite(), &m.data) {
                    Ok(None) => {
                        if mismatch.take().is_some() {
                            log.info("the suite block agrees with the plant bridge's again");
                        }
                    }
                    Ok(Some(d)) => {
                        let msg = mismatch_message(&d);
                        log.error(&msg);
                        diag.report(DiagnosticStatus::ERROR, &msg, &[], last_state.as_ref().map_or(0.0, |s| s.2));
                        mismatch = Some(msg);
                    }
                    Err(e) => log.warn(&format!("unreadable suite block from the plant bridge: {e}")),
                }
            }
            Some(Ok((m, _))) = diags.next() => {
                let Some(b) = BridgeStatus::from_diagnostics(&m, &bridge_name) else { continue };
                let applies = b.applies_commands();
                if bridge_applies && !applies && follower.current().is_some() {
                    // Nothing of before may act once it applies commands again: the arm
                    // has gone elsewhere meanwhile.
                    log.info(&format!("the plant bridge stopped applying commands ({}): the plans followed are dropped", b.mode));
                    follower.clear();
                    let _ = law.safe(Header::at(ros2_client::builtin_interfaces::Time::from_nanos(0)));
                }
                bridge_applies = applies;
            }
            Some(r) = trajs.next() => match r {
                Ok((m, _)) => match planned_trajectory(&m) {
                    Ok(Some(p)) => {
                        let now = last_state.as_ref().map(|s| s.2);
                        if p.plan_id != last_plan_id && now.is_some_and(|now| now >= p.end()) {
                            // A latched plan from before this node started (or one that came
                            // too late): a plan that holds its end would otherwise pull the arm
                            // back to where that plan left it, long after.
                            log.info(&format!("plan {} ended before it arrived: not followed", p.plan_id));
                            last_plan_id = p.plan_id;
                        } else if p.plan_id == last_plan_id && p.start > last_policy_start + 1e-9 {
                            // The next policy of the plan followed (receding horizon): it
                            // takes over at its start, the PI integral carrying on.
                            last_policy_start = p.start;
                            follower.offer(p);
                        } else if p.plan_id != last_plan_id {
                            log.info(&format!("plan {} ({} steps) starts at t = {:.3} s", p.plan_id, p.len(), p.start));
                            if let Some((_, _, now)) = &last_state {
                                if *now > p.start {
                                    let msg = format!("plan {} arrived {:.3} s after its start: its first {} steps are skipped (raise the planner's execute_lead)",
                                        p.plan_id, now - p.start, ((now - p.start) / p.dt).ceil());
                                    log.warn(&msg);
                                    diag.report(DiagnosticStatus::WARN, &msg, &[], *now);
                                }
                            }
                            last_plan_id = p.plan_id;
                            last_policy_start = p.start;
                            // Without a joint state yet, the first one decides.
                            plan_unchecked = now.is_none();
                            let start = p.start;
                            let id = p.plan_id;
                            if follower.current().is_none() {
                                law.new_plan(&p);
                            }
                            if follower.offer(p) {
                                log.info(&format!("plan {id} takes over from plan {} at t = {start:.3} s", follower.current().map_or(0, |c| c.plan_id)));
                            }
                        }
                    }
                    Ok(None) => log.debug(&format!("plan {} is not to be executed", m.plan_id)),
                    Err(e) => {
                        let msg = format!("rejected trajectory {}: {e}", m.plan_id);
                        log.warn(&msg);
                        diag.report(DiagnosticStatus::WARN, &msg, &[], last_state.as_ref().map_or(0.0, |s| s.2));
                    }
                },
                Err(e) => log.warn(&format!("trajectory: {e:?}")),
            },
            Some(r) = states.next() => {
                let Ok((m, _)) = r else { continue };
                let t = to_seconds(&m.header.stamp);
                let (theta, theta_dot) = (m.position.first().copied(), m.velocity.first().copied());
                let (Some(theta), Some(theta_dot)) = (theta, theta_dot) else {
                    diag.report(DiagnosticStatus::WARN, "rejected a joint state without position or velocity", &[], t);
                    continue;
                };
                if !(theta.is_finite() && theta_dot.is_finite() && t.is_finite()) {
                    let msg = format!("rejected a non-finite joint state (theta {theta}, theta_dot {theta_dot})");
                    log.warn(&msg);
                    diag.report(DiagnosticStatus::WARN, &msg, &[], t);
                    continue;
                }
                let stamp_ns = m.header.stamp.to_nanos();
                // The load cell's reading of this step, or of the one before if it is late.
                let window = (2.0 * params.period() * 1e9) as i64;
                let pam_torque = last_pam
                    .filter(|(s, _)| *s <= stamp_ns && stamp_ns - *s <= window)
                    .map(|(_, v)| v);
                let sample = ArmSample { t, theta, theta_dot, pam_torque };
                if stale {
                    log.info("joint states are back: resuming");
                    stale = false;
                }
                if std::mem::take(&mut plan_unchecked) && follower.current().is_some_and(|p| t >= p.end()) {
                    log.info(&format!("plan {} ended before this node saw the arm: not followed", follower.current().map_or(0, |p| p.plan_id)));
                    follower.drop_current();
                    if let Some(p) = follower.current() { law.new_plan(p); }
                }
                // A plan that has ended is dropped; a waiting one takes over at its start.
                match follower.advance(t) {
                    Switch::Continued(_) => {}
                    Switch::To(id) => {
                        log.info(&format!("plan {id} took over at t = {t:.3} s"));
                        if let Some(p) = follower.current() { law.new_plan(p); }
                    }
                    Switch::Finished(id) => {
                        log.info(&format!("plan {id} finished"));
                        if let Some(p) = follower.current() { law.new_plan(p); }
                    }
                    Switch::None => {}
                }
                if let Some(p) = watch.changed() {
                    match law.reconfigure(&p) {
                        Ok(()) => log.info("parameters changed: applied from this step"),
                        Err(e) => log.warn(&format!("parameters changed but not applied: {e}")),
                    }
                    params = p;
                }
                if let Some(msg) = &mismatch {
                    // Repeated (at most once a second, by `report`), so that a monitor that
                    // came after the first report sees it too.
                    diag.report(DiagnosticStatus::ERROR, msg, &[], t);
                    match cmd_pub.publish(law.safe(m.header.clone())) {
                        Ok(()) => published += 1,
                        Err(_) => failed += 1,
                    }
                    last_state = Some((Instant::now(), m.header, t));
                    continue;
                }
                let (cmd, status) = law.command(m.header.clone(), &sample, follower.current());
                if let Some(sp) = &state_pub {
                    if steps.is_multiple_of(CONTROLLER_STATE_EVERY) {
                        if let Some(st) = law.controller_state(&sample, follower.current(), &cmd) {
                            let _ = sp.publish(st);
                        }
                    }
                    steps += 1;
                }
                let report = last_status
                    .is_none_or(|(s, at)| s != status || at.elapsed() >= Duration::from_secs(1));
                if report {
                    let level = L::level(&status);
                    diag.report(level, &status.to_string(), &L::values(&cmd), t);
                    last_status = Some((status, Instant::now()));
                }
                match cmd_pub.publish(cmd) {
                    Ok(()) => published += 1,
                    Err(e) => {
                        failed += 1;
                        log.warn(&format!("could not publish the command: {e:?}"));
                    }
                }
                last_state = Some((Instant::now(), m.header, t));
            }
            _ = watchdog.tick() => {
                let limit = Duration::from_secs_f64(params.period() * params.stale_periods() as f64);
                if let Some((at, header, t)) = &last_state {
                    if at.elapsed() > limit {
                        let msg = format!("no joint state for {} periods: safe command", params.stale_periods());
                        if !stale {
                            stale = true;
                            log.warn(&msg);
                            match cmd_pub.publish(law.safe(header.clone())) {
                                Ok(()) => published += 1,
                                Err(_) => failed += 1,
                            }
                        }
                        // Said again once a second while it lasts (a monitor that joins
                        // late, or a report lost, still sees it).
                        diag.report(DiagnosticStatus::WARN, &msg, &[], *t);
                    }
                }
            }
        }
    }
    // What a recorder's count is checked against.
    log.info(&format!(
        "shutting down: published {published} commands, {failed} failed"
    ));
    Ok(())
}

/// The diagnostic of a node whose suite block differs from the plant bridge's.
fn mismatch_message(difference: &str) -> String {
    format!(
        "this node's model or limits differ from the plant bridge's: {difference}; sending \
         only safe commands until they agree (restart it with the suite's parameters)"
    )
}
