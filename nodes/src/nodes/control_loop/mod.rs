//! The loop both controllers share: follow the latest executable plan from
//! `planner/trajectory` (a new one takes over at its own start), answer every joint state
//! with one command stamped like it, go safe (and say so on `/diagnostics`) when the joint
//! states stop, and reject bad input. The logic is [`core::LoopCore`]; [`run`] is its I/O.

pub mod core;

use self::core::{LoopCore, Note};
use super::bridge_status::{self, BridgeStatus};
use super::{shutdown_signal, NodeError};
use crate::ros::params::NodeParams;
use crate::ros::{qos, Logger, RosNode};
use crate::topics;
use futures::StreamExt;
use pe_hybrid::control::{PlannedTrajectory, Sample, StepLaw};
use pe_hybrid::suite::SuiteBlock;
use pe_hybrid_msgs::*;
use serde::Serialize;
use std::time::{Duration, Instant};

/// A controller node's law: its core law (shared with the offline closed loop) and how its
/// commands and status go on the wire.
pub trait ControlLaw {
    type Core: StepLaw;
    type Msg: Serialize + RosType + Send + std::fmt::Debug + 'static;
    type Params: ControllerParams;
    /// What a command says about itself: compared step to step, formatted for
    /// `/diagnostics` only when it changes (and once a second).
    type Status: Copy + PartialEq + std::fmt::Display;
    /// The core law of these parameters.
    fn core(params: &Self::Params) -> Result<Self::Core, String>;
    /// New parameters (set at run time), from the next command on; the law's state (the PI
    /// integral, the LQR's hold) is kept.
    fn reconfigure(core: &mut Self::Core, params: &Self::Params) -> Result<(), String>;
    /// The command message of a core output.
    fn message(header: Header, out: &<Self::Core as StepLaw>::Output) -> Self::Msg;
    /// The status of a core output.
    fn status(out: &<Self::Core as StepLaw>::Output) -> Self::Status;
    /// The diagnostic level of a status.
    fn level(status: &Self::Status) -> u8;
    /// The values reported with a status (formatted only when reported).
    fn values(msg: &Self::Msg) -> Vec<(&'static str, String)>;
    /// Whether this law publishes `~/controller_state`.
    const CONTROLLER_STATE: bool = false;
    /// `~/controller_state` of a step (joint_trajectory_controller's layout), while a plan
    /// has a step.
    fn controller_state(
        _sample: &Sample,
        _plan: Option<&PlannedTrajectory>,
        _cmd: &Self::Msg,
    ) -> Option<JointTrajectoryControllerState> {
        None
    }
}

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

/// Checks the joint a controller drives: named.
pub fn validate_joint_name(name: &str) -> Result<(), String> {
    if name.trim().is_empty() {
        return Err(format!(
            "parameter `joint_name` = {name:?} must name the joint the joint states carry"
        ));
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
    /// The joint this controller drives, as the joint states name it.
    fn joint_name(&self) -> &str;
    /// `~/controller_state` every this many steps, for a law that publishes it (0: never).
    fn controller_state_every(&self) -> u32 {
        0
    }
}

/// Runs a controller node until SIGINT/SIGTERM.
pub async fn run<L: ControlLaw>(
    mut rn: RosNode<L::Params>,
    command_topic: &str,
) -> Result<(), NodeError> {
    let cfg = |e: String| NodeError::Config(e);
    let mut core = LoopCore::<L>::new(rn.params()).map_err(cfg)?;
    let trajs = rn
        .subscription::<HybridTrajectory>(topics::PLANNER_TRAJECTORY, qos::plans())
        .map_err(cfg)?;
    let states = rn
        .subscription::<JointState>(topics::JOINT_STATES, qos::reliable(10))
        .map_err(cfg)?;
    let pams = rn
        .subscription::<PamState>(topics::PAM_STATE, qos::reliable(10))
        .map_err(cfg)?;
    let cmd_pub = rn
        .publisher::<L::Msg>(command_topic, qos::stream())
        .map_err(cfg)?;
    let suites = rn
        .subscription::<StringMsg>(topics::SUITE, qos::latched())
        .map_err(cfg)?;
    let (diags, bridge_name) = bridge_status::subscribe(&mut rn).map_err(cfg)?;
    let state_pub = match L::CONTROLLER_STATE {
        true => Some(
            rn.publisher::<JointTrajectoryControllerState>("~/controller_state", qos::reliable(10))
                .map_err(cfg)?,
        ),
        false => None,
    };
    let mut diag = rn.diagnostics().map_err(cfg)?;
    rn.spin().map_err(cfg)?;
    let log = rn.logger.clone();
    log.info(&format!(
        "publishing {}",
        rn.names.resolve(command_topic).unwrap_or_default()
    ));
    let (mut trajs, mut states, mut pams) = (
        Box::pin(trajs.async_stream()),
        Box::pin(states.async_stream()),
        Box::pin(pams.async_stream()),
    );
    let (mut suites, mut diags) = (
        Box::pin(suites.async_stream()),
        Box::pin(diags.async_stream()),
    );
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let (mut published, mut failed) = (0u64, 0u64);
    let mut watch = rn.param_watch();
    let mut watchdog = tokio::time::interval(Duration::from_secs_f64(core.params().period()));
    watchdog.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            // Biased: a step's PAM state is taken before its joint state when both are ready.
            biased;
            _ = &mut shutdown => break,
            Some(Ok((m, _))) = pams.next() => core.on_pam_state(&m),
            Some(Ok((m, _))) = suites.next() => core.on_suite(&m.data),
            Some(Ok((m, _))) = diags.next() => {
                if let Some(b) = BridgeStatus::from_diagnostics(&m, &bridge_name) { core.on_bridge_status(&b) }
            }
            Some(r) = trajs.next() => match r {
                Ok((m, _)) => core.on_trajectory(&m),
                Err(e) => log.warn(&format!("trajectory: {e:?}")),
            },
            Some(Ok((m, _))) = states.next() => {
                if let Some(p) = watch.changed() { core.on_params(p) }
                core.on_joint_state(&m, Instant::now());
            }
            _ = watchdog.tick() => core.on_tick(Instant::now()),
        }
        let out = core.outbox();
        if let Some(cmd) = out.command.take() {
            match cmd_pub.publish(cmd) {
                Ok(()) => published += 1,
                Err(e) => {
                    failed += 1;
                    log.warn(&format!("could not publish the command: {e:?}"));
                }
            }
        }
        if let (Some(st), Some(sp)) = (out.controller_state.take(), &state_pub) {
            let _ = sp.publish(st);
        }
        for n in out.notes.drain(..) {
            say(&log, &mut diag, n);
        }
    }
    // What a recorder's count is checked against.
    log.info(&format!(
        "shutting down: published {published} commands, {failed} failed"
    ));
    Ok(())
}

/// A note of the loop's core, to the log or to `/diagnostics`.
fn say(log: &Logger, diag: &mut crate::ros::diagnostics::Diagnostics, n: Note) {
    match n {
        Note::Debug(s) => log.debug(&s),
        Note::Info(s) => log.info(&s),
        Note::Warn(s) => log.warn(&s),
        Note::Error(s) => log.error(&s),
        Note::Diag(level, msg, values, t) => diag.report(level, &msg, &values, t),
    }
}
