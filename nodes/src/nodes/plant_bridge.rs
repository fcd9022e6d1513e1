//! The plant bridge: runs a plant (the simulated arm; the hardware bridge is the other
//! implementation of the same `Plant` trait) at `rate` Hz, applies the latest valid commands,
//! and publishes `joint_states`, `pam/state` and `/clock`.
//!
//! With `lockstep: true` plant time advances only once the commands answering this step's
//! state have arrived (or `lockstep_timeout` passes), so a 10 s task runs faster than real
//! time and repeats exactly; otherwise it runs on the wall clock.

use super::{shutdown_signal, NodeError};
use crate::ros::params::NodeParams;
use crate::ros::time::to_time;
use crate::ros::{qos, RosNode};
use crate::topics;
use futures::StreamExt;
use pe_hybrid::model::ModelParams;
use pe_hybrid::plant::{Command, Measurement, Plant, SimConfig, SimPlant};
use pe_hybrid_msgs::*;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The bridge's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantBridgeParams {
    /// `sim` (the simulated arm) or `hardware` (the UDP bridge; not available yet).
    pub mode: String,
    /// Control rate [Hz]; the plant advances 1/rate per step.
    pub rate: f64,
    /// Advance only when the step's commands have arrived.
    pub lockstep: bool,
    /// In lockstep, the longest wait for a step's commands (wall time) [s].
    pub lockstep_timeout: f64,
    /// A command older than this many periods is stale: that actuator goes safe.
    pub command_timeout_periods: u32,
    /// Publish `/clock` with the plant time.
    pub publish_clock: bool,
    /// If either actuator's commands go stale, both go safe (a hybrid half-driven can
    /// overshoot).
    pub safe_together: bool,
    /// The joint's name in `joint_states`.
    pub joint_name: String,
    /// If set, on shutdown write the loop's timing figures (command latency, period jitter)
    /// as JSON to this file.
    pub stats_file: String,
    /// Before the first step, wait until this many subscribers have matched both the joint
    /// states and the PAM states (0: start at once). A volatile topic's samples published
    /// before a subscriber is matched never reach it; a recorder that must hold every sample
    /// of a run is started first and counted here.
    pub wait_for_subscribers: u32,
    pub sim: SimConfig,
    pub model: ModelParams,
}

impl Default for PlantBridgeParams {
    fn default() -> Self {
        Self {
            mode: "sim".into(),
            rate: 250.0,
            lockstep: false,
            lockstep_timeout: 0.2,
            command_timeout_periods: 3,
            publish_clock: true,
            safe_together: true,
            joint_name: "knee".into(),
            stats_file: String::new(),
            wait_for_subscribers: 0,
            sim: SimConfig::default(),
            model: ModelParams::default(),
        }
    }
}

impl NodeParams for PlantBridgeParams {
    fn validate(&self) -> Result<(), String> {
        if self.mode != "sim" && self.mode != "hardware" {
            return Err(format!(
                "parameter `mode` = {} must be `sim` or `hardware`",
                self.mode
            ));
        }
        if !(self.rate.is_finite() && self.rate >= 1.0 && self.rate <= 5000.0) {
            return Err(format!(
                "parameter `rate` = {} is out of range: must be in [1, 5000] Hz",
                self.rate
            ));
        }
        if !(self.lockstep_timeout.is_finite()
            && self.lockstep_timeout > 0.0
            && self.lockstep_timeout <= 10.0)
        {
            return Err(format!(
                "parameter `lockstep_timeout` = {} must be in (0, 10] s",
                self.lockstep_timeout
            ));
        }
        if self.command_timeout_periods == 0 {
            return Err("parameter `command_timeout_periods` = 0 must be >= 1".into());
        }
        if self.sim.substeps == 0 || self.sim.substeps > 1000 {
            return Err(format!(
                "parameter `sim.substeps` = {} must be in [1, 1000]",
                self.sim.substeps
            ));
        }
        if !(self.sim.motor_limit.is_finite() && self.sim.motor_limit >= 0.0) {
            return Err(format!(
                "parameter `sim.motor_limit` = {} must be finite and >= 0",
                self.sim.motor_limit
            ));
        }
        for (k, v) in [
            ("sim.noise.angle_std", self.sim.noise.angle_std),
            ("sim.noise.velocity_std", self.sim.noise.velocity_std),
            ("sim.noise.pressure_std", self.sim.noise.pressure_std),
            ("sim.noise.force_std", self.sim.noise.force_std),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("parameter `{k}` = {v} must be finite and >= 0"));
            }
        }
        let p = &self.model.pam;
        if !(self.sim.initial_pressure >= p.regulator_min
            && self.sim.initial_pressure <= p.regulator_max)
        {
            return Err(format!(
                "parameter `sim.initial_pressure` = {} is outside the regulator range",
                self.sim.initial_pressure
            ));
        }
        self.model.validate().map_err(|e| format!("model.{e}"))
    }
}

/// The latest accepted command of one actuator, with the plant step it answers.
#[derive(Debug, Clone, Copy)]
struct Latest {
    value: f64,
    step: i64,
}

fn stamp_ns(h: &Header) -> i64 {
    h.stamp.to_nanos()
}

pub async fn run() -> Result<(), NodeError> {
    let mut rn = RosNode::<PlantBridgeParams>::start("plant_bridge", "/pe_arm")
        .map_err(NodeError::Config)?;
    let params = rn.params();
    if params.mode == "hardware" {
        return Err(NodeError::Config(
            "parameter `mode` = hardware: the hardware bridge is not available in this build; use `sim`".into(),
        ));
    }
    let cfg = |e: String| NodeError::Config(e);
    let js_pub = rn
        .publisher::<JointState>(topics::JOINT_STATES, qos::stream())
        .map_err(cfg)?;
    let pam_pub = rn
        .publisher::<PamState>(topics::PAM_STATE, qos::stream())
        .map_err(cfg)?;
    let clock_pub = rn
        .publisher::<Clock>("/clock", qos::reliable(1))
        .map_err(cfg)?;
    let pcmd_sub = rn
        .subscription::<PressureCommand>(topics::PRESSURE_COMMAND, qos::reliable(10))
        .map_err(cfg)?;
    let mcmd_sub = rn
        .subscription::<MotorCommand>(topics::MOTOR_COMMAND, qos::reliable(10))
        .map_err(cfg)?;
    let mut diag = rn.diagnostics().map_err(cfg)?;
    rn.spin().map_err(cfg)?;
    let log = rn.logger.clone();

    let mut plant: Box<dyn Plant + Send> = Box::new(SimPlant::new(&params.model, &params.sim));
    let dt = 1.0 / params.rate;
    let dt_ns = (dt * 1e9).round() as i64;
    log.info(&format!(
        "simulated arm at {} Hz, {}",
        params.rate,
        if params.lockstep {
            "lockstep"
        } else {
            "real time"
        }
    ));
    let mut pcmds = Box::pin(pcmd_sub.async_stream());
    let mut mcmds = Box::pin(mcmd_sub.async_stream());
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    if params.wait_for_subscribers > 0 {
        let n = params.wait_for_subscribers as usize;
        log.info(&format!(
            "waiting for {n} subscribers on the joint and PAM states"
        ));
        let mut poll = tokio::time::interval(Duration::from_millis(10));
        let mut since = std::time::Instant::now();
        loop {
            tokio::select! {
                _ = &mut shutdown => return Ok(()),
                _ = poll.tick() => {}
            }
            let (js, pam) = (
                js_pub.get_subscription_count(&rn.node),
                pam_pub.get_subscription_count(&rn.node),
            );
            if js >= n && pam >= n {
                log.info(&format!(
                    "{js} subscribers on the joint states, {pam} on the PAM states: starting"
                ));
                break;
            }
            if since.elapsed() > Duration::from_secs(10) {
                log.warn(&format!("still waiting: {js} subscribers on the joint states, {pam} on the PAM states, of {n}"));
                since = std::time::Instant::now();
            }
        }
    }
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(dt));
    // Burst: after a stall the plant catches up, so plant time keeps pace with the wall clock.
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);

    let (mut pressure, mut motor): (Option<Latest>, Option<Latest>) = (None, None);
    // Timing: from publishing a joint state to holding both commands answering it, and the
    // start-to-start period of the steps.
    let mut latencies_us: Vec<f64> = Vec::new();
    let mut periods_us: Vec<f64> = Vec::new();
    let mut last_start: Option<std::time::Instant> = None;
    let mut rejected: u64 = 0;
    let mut lockstep_timeouts: u64 = 0;
    // Rejections since the last diagnostic report.
    let (mut rejected_p, mut rejected_m) = (false, false);
    let mut last_rejected = String::new();
    let mut step: i64 = 0;
    // (joint states, PAM states) published, and publications that failed.
    let mut published: (u64, u64) = (0, 0);
    let mut publish_failures: u64 = 0;
    let reg = (
        params.model.pam.regulator_min,
        params.model.pam.regulator_max,
    );
    let motor_limit = params.sim.motor_limit;
    'run: loop {
        let t = step as f64 * dt;
        let now_ns = step * dt_ns;
        let m: Measurement = match plant.read() {
            Ok(m) => m,
            Err(e) => return Err(NodeError::Runtime(format!("plant: {e}"))),
        };
        let step_start = std::time::Instant::now();
        if let Some(prev) = last_start {
            periods_us.push((step_start - prev).as_secs_f64() * 1e6);
        }
        last_start = Some(step_start);
        let header = Header::at(ros2_client::builtin_interfaces::Time::from_nanos(now_ns));
        let pam_ok = pam_pub.publish(PamState {
            header: header.clone(),
            pressure: m.pressure,
            pressure_command: m.pressure_command,
            force: m.force,
            torque: m.pam_torque,
            contraction: m.contraction,
        });
        let js_ok = js_pub.publish(JointState {
            header: header.clone(),
            name: vec![params.joint_name.clone()],
            position: vec![m.theta],
            velocity: vec![m.theta_dot],
            effort: vec![m.total_torque()],
        });
        for (what, r, n) in [
            (
                "PAM state",
                pam_ok.map_err(|e| format!("{e:?}")),
                &mut published.1,
            ),
            (
                "joint state",
                js_ok.map_err(|e| format!("{e:?}")),
                &mut published.0,
            ),
        ] {
            match r {
                Ok(()) => *n += 1,
                Err(e) => {
                    publish_failures += 1;
                    if publish_failures <= 5 || publish_failures.is_multiple_of(1000) {
                        log.warn(&format!(
                            "step {step}: could not publish the {what} ({e}); {publish_failures} failures so far"
                        ));
                    }
                }
            }
        }
        if params.publish_clock {
            let _ = clock_pub.publish(Clock { clock: to_time(t) });
        }

        // Gather commands until this step's arrive (lockstep) or the next tick (real time).
        let mut timed_out = false;
        let mut answered = false;
        let published = std::time::Instant::now();
        let deadline =
            tokio::time::Instant::now() + Duration::from_secs_f64(params.lockstep_timeout);
        loop {
            let have_both =
                pressure.is_some_and(|c| c.step == step) && motor.is_some_and(|c| c.step == step);
            if have_both && !answered {
                answered = true;
                latencies_us.push(published.elapsed().as_secs_f64() * 1e6);
            }
            if params.lockstep && have_both {
                break;
            }
            tokio::select! {
                _ = &mut shutdown => break 'run,
                _ = tokio::time::sleep_until(deadline), if params.lockstep => {
                    timed_out = true;
                    break;
                }
                _ = ticker.tick(), if !params.lockstep => break,
                Some(Ok((c, _))) = pcmds.next() => {
                    let ok = c.pressure.is_finite() && c.pressure >= reg.0 - 1e-9 && c.pressure <= reg.1 + 1e-9;
                    if ok {
                        pressure = Some(Latest { value: c.pressure, step: stamp_ns(&c.header) / dt_ns.max(1) });
                    } else {
                        rejected += 1;
                        last_rejected = format!("pressure {} MPa", c.pressure);
                        if !rejected_p {
                            log.warn(&format!("rejected pressure command {} MPa: outside [{}, {}] or not finite", c.pressure, reg.0, reg.1));
                        }
                        rejected_p = true;
                    }
                }
                Some(Ok((c, _))) = mcmds.next() => {
                    let ok = c.torque.is_finite() && c.torque.abs() <= motor_limit + 1e-9;
                    if ok {
                        motor = Some(Latest { value: c.torque, step: stamp_ns(&c.header) / dt_ns.max(1) });
                    } else {
                        rejected += 1;
                        last_rejected = format!("motor {} N m", c.torque);
                        if !rejected_m {
                            log.warn(&format!("rejected motor command {} N m: over the limit {motor_limit} or not finite", c.torque));
                        }
                        rejected_m = true;
                    }
                }
            }
        }

        if timed_out {
            lockstep_timeouts += 1;
        }
        // Stale commands are not applied: that actuator goes safe.
        let timeout = params.command_timeout_periods as i64;
        let fresh = |c: Option<Latest>| c.filter(|c| step - c.step < timeout && c.step <= step);
        let (mut p, mut mo) = (fresh(pressure), fresh(motor));
        if params.safe_together && (p.is_none() || mo.is_none()) {
            (p, mo) = (None, None);
        }
        let cmd = Command {
            pressure: p.map_or(Command::SAFE.pressure, |c| c.value),
            motor_torque: mo.map_or(Command::SAFE.motor_torque, |c| c.value),
        };
        let (level, mut message) = match (p.is_some(), mo.is_some()) {
            (true, true) => (DiagnosticStatus::OK, "running".to_string()),
            (false, false) if fresh(pressure).is_some() || fresh(motor).is_some() => (
                DiagnosticStatus::WARN,
                format!(
                    "{} commands stale: PAM vented, motor off",
                    if fresh(pressure).is_none() {
                        "pressure"
                    } else {
                        "motor"
                    }
                ),
            ),
            (false, false) => (
                DiagnosticStatus::WARN,
                "no fresh commands: PAM vented, motor off".to_string(),
            ),
            (false, true) => (
                DiagnosticStatus::WARN,
                "pressure commands stale: PAM vented".to_string(),
            ),
            (true, false) => (
                DiagnosticStatus::WARN,
                "motor commands stale: motor off".to_string(),
            ),
        };
        let level = if rejected_p || rejected_m {
            let what = match (rejected_p, rejected_m) {
                (true, true) => "rejected pressure and motor commands",
                (true, false) => {
                    "rejected pressure commands (outside the regulator range or not finite)"
                }
                _ => "rejected motor commands (over the motor limit or not finite)",
            };
            message = format!("{what}; {message}");
            DiagnosticStatus::WARN
        } else {
            level
        };
        if diag.wants(level, &message) {
            diag.report(
                level,
                &message,
                &[
                    ("time", format!("{t:.3}")),
                    ("theta", format!("{:.4}", m.theta)),
                    ("rejected_commands", rejected.to_string()),
                    ("lockstep_timeouts", lockstep_timeouts.to_string()),
                    ("last_rejected", last_rejected.clone()),
                ],
                t,
            );
            rejected_p = false;
            rejected_m = false;
        }
        if let Err(e) = plant.write(&cmd) {
            log.warn(&format!("plant refused a command: {e}"));
        }
        if let Err(e) = plant.advance(dt) {
            return Err(NodeError::Runtime(format!("plant: {e}")));
        }
        step += 1;
        if params.lockstep {
            // Let other tasks (the spinner) run even when every step's commands are ready.
            tokio::task::yield_now().await;
        }
    }
    let mut stats = timing_stats(&latencies_us, &periods_us, dt);
    stats["joint_states_published"] = published.0.into();
    stats["pam_states_published"] = published.1.into();
    stats["publish_failures"] = publish_failures.into();
    log.info(&format!("loop timing: {stats}"));
    if !params.stats_file.is_empty() {
        if let Err(e) = std::fs::write(&params.stats_file, stats.to_string()) {
            log.warn(&format!("cannot write {}: {e}", params.stats_file));
        }
    }
    log.info("shutting down");
    Ok(())
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

/// Latency percentiles and period jitter, as JSON.
fn timing_stats(latencies_us: &[f64], periods_us: &[f64], dt: f64) -> serde_json::Value {
    let mut l = latencies_us.to_vec();
    l.sort_by(f64::total_cmp);
    let mut p = periods_us.to_vec();
    p.sort_by(f64::total_cmp);
    let nominal = dt * 1e6;
    let mean = if p.is_empty() {
        f64::NAN
    } else {
        p.iter().sum::<f64>() / p.len() as f64
    };
    let std = if p.is_empty() {
        f64::NAN
    } else {
        (p.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / p.len() as f64).sqrt()
    };
    let mut dev: Vec<f64> = p.iter().map(|x| (x - nominal).abs()).collect();
    dev.sort_by(f64::total_cmp);
    serde_json::json!({
        "steps_answered": l.len(),
        "latency_us_p50": percentile(&l, 0.5),
        "latency_us_p99": percentile(&l, 0.99),
        "latency_us_max": l.last().copied().unwrap_or(f64::NAN),
        "period_us_nominal": nominal,
        "period_us_mean": mean,
        "period_us_std": std,
        "period_jitter_us_p99": percentile(&dev, 0.99),
        "period_jitter_us_max": dev.last().copied().unwrap_or(f64::NAN),
    })
}
