//! The plant bridge: drives one plant through the [`PlantDriver`] seam (the simulated arm,
//! or the real arm's I/O board over UDP), publishes `joint_states`, `pam/state` and `/clock`
//! for every sample the plant gives, and applies what the safety layer ([`Guard`]) lets
//! through of the controllers' commands. It is a managed (lifecycle) node: it starts
//! inactive, reading and publishing but applying nothing until activated.
//!
//! With `lockstep: true` (simulation only) plant time advances only once the commands
//! answering this step's state have arrived (or `lockstep_timeout` passes).

mod params;
mod report;
mod timing;

pub use params::{BoardParams, PlantBridgeParams, PlantMode};

use super::{shutdown_signal, NodeError};
use crate::plant_link::{PlantDriver, Sample, SimDriver, UdpDriver};
use crate::ros::lifecycle::{LifecycleRequest, LifecycleServer};
use crate::ros::time::to_time;
use crate::ros::{qos, RosNode};
use crate::topics;
use futures::StreamExt;
use pe_hybrid::lifecycle::{CallbackResult, PrimaryState, Transition};
use pe_hybrid::plant::SimPlant;
use pe_hybrid::safety::guard::Arbitration;
use pe_hybrid::safety::{Decision, Fault, Guard};
use pe_hybrid::suite::SuiteBlock;
use pe_hybrid_msgs::*;
use report::Reporter;
use std::time::{Duration, Instant};
use timing::LoopTiming;

/// The arbitration settings of the parameters.
fn arbitration(p: &PlantBridgeParams) -> Arbitration {
    Arbitration {
        period: 1.0 / p.rate,
        command_timeout_periods: p.command_timeout_periods,
        safe_together: p.safe_together,
        pressure_range: (p.model.pam.regulator_min, p.model.pam.regulator_max),
        motor_range: p.sim.motor_limit,
        inertia: p.model.arm.inertia,
        // The gravity term is -mgl sin(theta) (restoring); the model's convention flips it.
        mgl: -p.model.gravity_sign() * p.model.mgl(),
    }
}

pub async fn run() -> Result<(), NodeError> {
    // Before the DDS participant: its threads (rustdds's event loop and discovery, which
    // carry every sample of the loop) inherit the scheduling policy, priority and CPU set.
    let refused = RosNode::<PlantBridgeParams>::preload("plant_bridge", "/pe_arm")
        .map(|p| p.realtime.apply())
        .unwrap_or_default();
    let rn = RosNode::<PlantBridgeParams>::start("plant_bridge", "/pe_arm")
        .map_err(NodeError::Config)?;
    let params = rn.params();
    for refused in refused {
        rn.logger.warn(&refused);
    }
    let dt = 1.0 / params.rate;
    match params.mode {
        PlantMode::Sim => {
            let arm = params.sim_model().map_err(NodeError::Config)?;
            if !params.sim_model_file.is_empty() {
                rn.logger.info(&format!(
                    "the simulated arm follows {} (the suite's model is the parameters' `model`)",
                    params.sim_model_file
                ));
            }
            let plant = SimPlant::new(&arm, &params.sim);
            run_with(rn, SimDriver::new(plant, dt, params.lockstep)).await
        }
        PlantMode::Hardware => {
            let b = &params.board;
            let driver = UdpDriver::connect(
                &b.bind,
                &b.address,
                &params.hardware,
                &params.model,
                b.velocity_cutoff,
            )
            .await
            .map_err(NodeError::Config)?;
            run_with(rn, driver).await
        }
    }
}

/// The knee's transform at plant time `t`, angle `theta`: `shank` in `base_link`.
fn knee_transform(t: f64, theta: f64) -> TFMessage {
    use pe_hybrid_msgs::motion::{Quaternion, Transform, Vector3};
    let [x, y, z, w] = pe_hybrid::urdf::knee_rotation(theta);
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: to_time(t),
                frame_id: pe_hybrid::urdf::BASE_FRAME.into(),
            },
            child_frame_id: pe_hybrid::urdf::LINK_FRAME.into(),
            transform: Transform {
                translation: Vector3::default(),
                rotation: Quaternion { x, y, z, w },
            },
        }],
    }
}

/// The sample being answered.
struct Pending {
    sample: Sample,
    published: Instant,
    answered: bool,
}

/// The bridge's loop over any plant.
pub async fn run_with<D: PlantDriver>(
    mut rn: RosNode<PlantBridgeParams>,
    mut driver: D,
) -> Result<(), NodeError> {
    let cfg = NodeError::Config;
    let mut params = rn.params();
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
    let suite_pub = rn
        .publisher::<StringMsg>(topics::SUITE, qos::latched())
        .map_err(cfg)?;
    let desc_pub = rn
        .publisher::<StringMsg>(topics::ROBOT_DESCRIPTION, qos::latched())
        .map_err(cfg)?;
    // tf2's own QoS: reliable, volatile, depth 100.
    let tf_pub = rn
        .publisher::<TFMessage>(topics::TF, qos::reliable(100))
        .map_err(cfg)?;
    let diag = rn.diagnostics().map_err(cfg)?;
    let mut lifecycle = LifecycleServer::new(&mut rn).map_err(cfg)?;
    rn.spin().map_err(cfg)?;
    let log = rn.logger.clone();
    let mut watch = rn.param_watch();
    log.info(&driver.describe());
    // The block every node must share, for the controllers and the planner to check, with
    // the safety limits the planner keeps its tasks inside (announced again when they
    // change).
    let announce = |p: &PlantBridgeParams| {
        let block = SuiteBlock::new(&p.model, Some(p.sim.motor_limit)).with_safety(p.safety);
        let _ = suite_pub.publish(StringMsg {
            data: serde_json::to_string(&block).unwrap_or_default(),
        });
    };
    announce(&params);
    if params.robot_description {
        let limits = pe_hybrid::urdf::JointLimits {
            joint: params.joint_name.clone(),
            lower: params.safety.angle_min,
            upper: params.safety.angle_max,
            velocity: params.safety.velocity_limit,
            effort: params.safety.motor_torque_limit + params.model.limits.tau_p_max,
        };
        let urdf = pe_hybrid::urdf::arm_urdf(&params.model, &limits).map_err(cfg)?;
        let _ = desc_pub.publish(StringMsg { data: urdf });
    }
    // Every tf_every-th sample's transform goes on /tf.
    let tf_every = if params.tf_rate > 0.0 {
        ((params.rate / params.tf_rate).round() as u64).max(1)
    } else {
        0
    };
    let mut samples: u64 = 0;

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
        let mut since = Instant::now();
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
                since = Instant::now();
            }
        }
    }

    let dt = 1.0 / params.rate;
    let lockstep = driver.lockstep();
    let started = Instant::now();
    let now = || started.elapsed().as_secs_f64();
    let mut guard = Guard::new(params.safety, arbitration(&params));
    let mut reporter = Reporter::new(diag, log.clone());
    let mut timing = LoopTiming::new(dt);
    let mut pending: Option<Pending> = None;
    let mut lockstep_deadline = tokio::time::Instant::now();
    let mut lockstep_timeouts: u64 = 0;
    // Decisions made when the next sample came before both commands (real time).
    let mut late_decisions: u64 = 0;
    let mut published: (u64, u64) = (0, 0);
    let mut publish_failures: u64 = 0;
    let mut link_errors: u64 = 0;
    let mut last_sample_at = Instant::now();
    let mut autostart = params.autostart;
    let joint_name = params.joint_name.clone();
    // Sensor timeout and keep-alive checks, every period.
    let mut watchdog = tokio::time::interval(Duration::from_secs_f64(dt));
    watchdog.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);

    // Decides for the pending sample and applies it.
    macro_rules! decide {
        () => {
            if let Some(p) = pending.take() {
                let d: Decision = guard.decide();
                if let Err(e) = driver.apply(&d) {
                    link_errors += 1;
                    if guard.is_active() {
                        guard.latch(Fault::Link);
                    }
                    reporter.link_error(&e.to_string(), link_errors);
                }
                if lifecycle.is_active() && !guard.is_active() {
                    lifecycle.fail_from_active(
                        &guard
                            .fault()
                            .map_or("deactivated".into(), |f| f.to_string()),
                    );
                }
                reporter.status(
                    &d.status,
                    &p.sample,
                    guard.counters,
                    driver.link_counters(),
                    lockstep_timeouts,
                );
            }
        };
    }

    'run: loop {
        let can_advance =
            pending.is_none() || !lockstep || tokio::time::Instant::now() >= lockstep_deadline;
        tokio::select! {
            biased;
            _ = &mut shutdown => break 'run,
            r = driver.wait(), if can_advance => {
                // Real time: the next sample is due before both commands came; decide with
                // what is there (stale commands make their actuator safe).
                if pending.is_some() {
                    late_decisions += 1;
                }
                decide!();
                let sample = r.and_then(|()| driver.sample());
                let s = match sample {
                    Ok(s) => s,
                    Err(e) => {
                        link_errors += 1;
                        if guard.is_active() {
                            guard.latch(Fault::Link);
                        }
                        reporter.link_error(&e.to_string(), link_errors);
                        // Do not spin on a dead socket.
                        tokio::time::sleep(Duration::from_secs_f64(dt)).await;
                        continue 'run;
                    }
                };
                let step_start = Instant::now();
                timing.step_started(step_start);
                last_sample_at = step_start;
                if let Some(p) = watch.changed() {
                    guard.set_config(p.safety, arbitration(&p));
                    log.info("parameters changed: the new limits apply from this step");
                    if p.safety != params.safety {
                        announce(&p);
                    }
                    params = p;
                }
                guard.sensor(now(), &s.snapshot);
                let m = &s.measurement;
                let header = Header::at(to_time(m.time));
                let pam_ok = pam_pub.publish(PamState {
                    header: header.clone(),
                    pressure: m.pressure,
                    pressure_command: m.pressure_command,
                    force: m.force,
                    torque: m.pam_torque,
                    contraction: m.contraction,
                });
                let js_ok = js_pub.publish(JointState {
                    header,
                    name: vec![joint_name.clone()],
                    position: vec![m.theta],
                    velocity: vec![m.theta_dot],
                    effort: vec![m.total_torque()],
                });
                for (what, ok, n) in [("PAM state", pam_ok.is_ok(), &mut published.1), ("joint state", js_ok.is_ok(), &mut published.0)] {
                    if ok {
                        *n += 1;
                    } else {
                        publish_failures += 1;
                        reporter.publish_failure(what, publish_failures);
                    }
                }
                if params.publish_clock {
                    let _ = clock_pub.publish(Clock { clock: to_time(m.time) });
                }
                if tf_every > 0 && samples.is_multiple_of(tf_every) {
                    let _ = tf_pub.publish(knee_transform(m.time, m.theta));
                }
                samples += 1;
                if autostart {
                    autostart = autostart_step(&mut lifecycle, &mut guard, now(), started.elapsed() > AUTOSTART_PATIENCE, &log);
                }
                pending = Some(Pending { sample: s, published: step_start, answered: false });
                lockstep_deadline = tokio::time::Instant::now() + Duration::from_secs_f64(params.lockstep_timeout);
            }
            Some(r) = pcmds.next() => {
                if let Ok((c, _)) = r {
                    let at = crate::ros::time::to_seconds(&c.header.stamp);
                    if let Err(e) = guard.offer_pressure(c.pressure, at) {
                        reporter.refused(&e);
                    }
                }
                if let Some(p) = pending.as_mut() {
                    if !p.answered && guard.answered() {
                        p.answered = true;
                        timing.latency.record(p.published.elapsed().as_secs_f64() * 1e6);
                        decide!();
                    }
                }
            }
            Some(r) = mcmds.next() => {
                if let Ok((c, _)) = r {
                    let at = crate::ros::time::to_seconds(&c.header.stamp);
                    if let Err(e) = guard.offer_motor(c.torque, at) {
                        reporter.refused(&e);
                    }
                }
                if let Some(p) = pending.as_mut() {
                    if !p.answered && guard.answered() {
                        p.answered = true;
                        timing.latency.record(p.published.elapsed().as_secs_f64() * 1e6);
                        decide!();
                    }
                }
            }
            _ = tokio::time::sleep_until(lockstep_deadline), if lockstep && pending.is_some() => {
                lockstep_timeouts += 1;
                decide!();
            }
            _ = watchdog.tick() => {
                if driver.has_link() && guard.check_timeout(now()) {
                    if lifecycle.is_active() {
                        lifecycle.fail_from_active("no valid sensor data within sensor_timeout");
                    }
                    reporter.status_now(&guard.decide().status, guard.counters, driver.link_counters());
                }
                // A board that went silent (restarted, or never heard of us) learns our address.
                if driver.has_link() && last_sample_at.elapsed() > Duration::from_secs_f64(params.safety.sensor_timeout.max(dt * 5.0)) {
                    driver.keepalive();
                    last_sample_at = Instant::now();
                }
            }
            req = lifecycle.next() => match req {
                LifecycleRequest::ChangeState(t) => {
                    lifecycle.complete(t, |t| on_transition(&mut guard, t, now()));
                }
                LifecycleRequest::ClearFault(call) => {
                    let r = guard
                        .clear_fault(now())
                        .map(|()| "fault cleared; the bridge is inactive: activate to resume".to_string());
                    lifecycle.answer_clear_fault(call, r);
                }
            }
        }
        if lockstep {
            // Let other tasks (the spinner) run even when every step's commands are ready.
            tokio::task::yield_now().await;
        }
    }
    let mut stats = timing.to_json();
    stats["joint_states_published"] = published.0.into();
    stats["pam_states_published"] = published.1.into();
    stats["publish_failures"] = publish_failures.into();
    stats["lockstep_timeouts"] = lockstep_timeouts.into();
    stats["late_decisions"] = late_decisions.into();
    stats["commands_refused"] = guard.counters.refused.into();
    stats["faults_latched"] = guard.counters.faults_latched.into();
    if let Some(c) = driver.link_counters() {
        stats["link"] = report::link_json(&c);
    }
    // The log's line says how many periods were slow and the worst; the full list of them
    // (up to 4096) goes to `stats_file` only.
    let mut line = stats.clone();
    if let Some(slow) = line
        .as_object_mut()
        .and_then(|o| o.remove("slow_periods_unix_us"))
        .and_then(|v| v.as_array().cloned())
    {
        let at = |i: Option<&serde_json::Value>| i.and_then(|v| v[0].as_f64());
        line["slow_periods"] = serde_json::json!({
            "kept": slow.len(),
            "first_unix_s": at(slow.first()),
            "last_unix_s": at(slow.last()),
        });
    }
    log.info(&format!("loop timing: {line}"));
    if !params.stats_file.is_empty() {
        if let Err(e) = std::fs::write(&params.stats_file, stats.to_string()) {
            log.warn(&format!("cannot write {}: {e}", params.stats_file));
        }
    }
    log.info("shutting down");
    Ok(())
}

/// How long autostart waits for the plant to be ready (a board clears its boot latch with
/// the first commands it gets) before it tries anyway and reports why activation failed.
const AUTOSTART_PATIENCE: Duration = Duration::from_secs(5);

/// One sample's worth of autostart: configure, then activate once the guard would accept it
/// (or, after the patience ran out, once more to say why not). Returns whether to go on.
fn autostart_step(
    lifecycle: &mut LifecycleServer,
    guard: &mut Guard,
    now: f64,
    impatient: bool,
    log: &crate::ros::Logger,
) -> bool {
    if lifecycle.machine().primary() == Some(PrimaryState::Unconfigured) {
        if let Err(e) =
            lifecycle.local_transition(Transition::Configure, |t| on_transition(guard, t, now))
        {
            log.warn(&format!("autostart: {e}"));
            return false;
        }
    }
    if lifecycle.machine().primary() != Some(PrimaryState::Inactive) {
        return false;
    }
    if guard.can_activate(now).is_err() && !impatient {
        return true;
    }
    match lifecycle.local_transition(Transition::Activate, |t| on_transition(guard, t, now)) {
        Ok(PrimaryState::Active) => {}
        Ok(s) => log.warn(&format!(
            "autostart gave up: the bridge stays {s:?}; activate it through ~/change_state once the cause is gone"
        )),
        Err(e) => log.warn(&format!("autostart: {e}")),
    }
    false
}

/// The bridge's lifecycle callbacks: activate arms the guard (refused while a fault is
/// latched or the board is not ready), deactivate, cleanup and shutdown make the outputs
/// safe.
fn on_transition(guard: &mut Guard, t: Transition, now: f64) -> (CallbackResult, String) {
    match t {
        Transition::Activate => match guard.activate(now) {
            Ok(()) => (CallbackResult::Success, "active: applying commands".into()),
            Err(e) => (CallbackResult::Failure, format!("activate refused: {e}")),
        },
        Transition::Configure => (CallbackResult::Success, "configured".into()),
        _ => {
            guard.deactivate();
            (CallbackResult::Success, "outputs safe".into())
        }
    }
}
