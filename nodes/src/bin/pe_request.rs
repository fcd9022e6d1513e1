//! `pe_request`: asks the planner for a trajectory through its service, waits for it on the
//! trajectory topic, and (with `--execute`, the default) watches the arm follow it, then
//! prints the closed-loop tracking result: over the task's steps (after the lead-in, before
//! the controlled end), the motor peaks of the lead-in and the end, and how the arm came to
//! rest (docs/model.md §12).
//!
//! ```text
//! pe_request swing --freq 2 [--preset P] [--duration T] [--no-execute] [--json] [--ros-args ...]
//! pe_request swing-up [--hold 2] [--json]
//! pe_request excite [--duration 40] [--center 0.8] [--sweep 0.3] [--chirp-end 1]
//! ```

use clap::{Parser, Subcommand};
use futures::StreamExt;
use pe_hybrid_msgs::*;
use pe_hybrid_nodes::nodes::{run_main, NodeError};
use pe_hybrid_nodes::report::execution_score::{ExecutionScore, PhaseTimes, Scorer};
use pe_hybrid_nodes::ros::args::RosArgs;
use pe_hybrid_nodes::ros::params::NoParams;
use pe_hybrid_nodes::ros::time::to_seconds;
use pe_hybrid_nodes::ros::{qos, RosNode};
use pe_hybrid_nodes::topics;
use serde::Serialize;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "pe_request",
    about = "Request, execute and score a PE hybrid trajectory"
)]
struct Cli {
    #[command(subcommand)]
    task: Task,
    /// Plan only: do not execute.
    #[arg(long, global = true)]
    no_execute: bool,
    /// A preset ("" = the planner's default).
    #[arg(long, global = true, default_value = "")]
    preset: String,
    /// Duration [s] (0 = preset default).
    #[arg(
        long,
        global = true,
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    duration: f64,
    /// After the plan ends, keep watching this long [s] (default 2).
    #[arg(long, global = true)]
    hold: Option<f64>,
    /// Print the result as one JSON object.
    #[arg(long, global = true)]
    json: bool,
    /// Before asking, wait until the arm is at rest (|theta_dot| < 0.02 rad/s for 0.5 s of
    /// plant time), so the plan starts from a still arm.
    #[arg(long, global = true)]
    no_settle: bool,
    /// Give up after this long [s] of wall time.
    #[arg(long, global = true, default_value_t = 120.0)]
    timeout: f64,
}

#[derive(Subcommand)]
enum Task {
    /// The sinusoidal swing.
    Swing {
        #[arg(long, allow_negative_numbers = true)]
        freq: f64,
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        amplitude: f64,
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        offset: f64,
    },
    /// The swing-up.
    SwingUp {
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        target_angle: f64,
    },
    /// The identification experiment (record it, then `pe_identify BAG --out FILE`): a
    /// lead-in to the centre, then a chirp of the set point with a motor multisine and PAM
    /// pressure steps and ramps. Duration default 40 s.
    Excite {
        /// The set point's centre [rad] (0 = 0.8).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        center: f64,
        /// The set point's half range [rad] (0 = 0.3).
        #[arg(long, default_value_t = 0.0)]
        sweep: f64,
        /// The chirp's last frequency [Hz] (0 = 1).
        #[arg(long, default_value_t = 0.0)]
        chirp_end: f64,
    },
}

#[derive(Debug, Default, Serialize)]
struct Outcome {
    success: bool,
    message: String,
    plan_id: u64,
    cost: f64,
    iterations: u32,
    solve_time: f64,
    n_steps: u32,
    executed: bool,
    #[serde(flatten)]
    score: ExecutionScore,
    pressure_min: f64,
    pressure_max: f64,
    pressure_commands: usize,
    hold_seconds: f64,
    hold_max_abs_error: f64,
    /// The last reference angle (the swing-up's target).
    target: f64,
}

async fn run(cli: Cli, args: RosArgs) -> Result<Outcome, NodeError> {
    let mut rn = RosNode::<NoParams>::start_with("pe_request", "/pe_arm", &args)
        .map_err(NodeError::Config)?;
    let cfg = |e: String| NodeError::Config(e);
    let client = rn
        .client::<PlanTrajectoryRequest, PlanTrajectoryResponse>(
            topics::PLANNER_SERVICE,
            &plan_trajectory_service_type(),
        )
        .map_err(cfg)?;
    let traj_sub = rn
        .subscription::<HybridTrajectory>(topics::PLANNER_TRAJECTORY, qos::latched())
        .map_err(cfg)?;
    // Deep queues: a lockstep run streams faster than real time and every sample counts.
    let js_sub = rn
        .subscription::<JointState>(topics::JOINT_STATES, qos::reliable(10_000))
        .map_err(cfg)?;
    let p_sub = rn
        .subscription::<PressureCommand>(topics::PRESSURE_COMMAND, qos::reliable(10_000))
        .map_err(cfg)?;
    let m_sub = rn
        .subscription::<MotorCommand>(topics::MOTOR_COMMAND, qos::reliable(10_000))
        .map_err(cfg)?;
    let pam_sub = rn
        .subscription::<PamState>(topics::PAM_STATE, qos::reliable(10_000))
        .map_err(cfg)?;
    rn.spin().map_err(cfg)?;
    let task = match &cli.task {
        Task::Swing { .. } => "swing",
        Task::SwingUp { .. } => "swing_up",
        Task::Excite { .. } => "excite",
    };
    let mut req = PlanTrajectoryRequest {
        task: task.into(),
        preset: cli.preset.clone(),
        duration: cli.duration,
        execute: !cli.no_execute,
        ..Default::default()
    };
    match cli.task {
        Task::Swing {
            freq,
            amplitude,
            offset,
        } => {
            req.frequency = freq;
            req.amplitude = amplitude;
            req.offset = offset;
        }
        Task::SwingUp { target_angle } => req.target_angle = target_angle,
        Task::Excite {
            center,
            sweep,
            chirp_end,
        } => {
            req.offset = center;
            req.amplitude = sweep;
            req.frequency = chirp_end;
        }
    }
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(cli.timeout);
    let timeout = |what: &str| NodeError::Runtime(format!("timed out waiting for {what}"));

    // Subscribe before asking, so nothing is missed.
    let mut states = Box::pin(js_sub.async_stream());
    let mut pcmds = Box::pin(p_sub.async_stream());
    let mut mcmds = Box::pin(m_sub.async_stream());
    let mut pams = Box::pin(pam_sub.async_stream());
    let mut trajs = Box::pin(traj_sub.async_stream());

    tokio::time::timeout_at(deadline, client.wait_for_service(&rn.node))
        .await
        .map_err(|_| timeout("the planner service"))?;
    if !cli.no_execute && !cli.no_settle {
        let mut still_since: Option<f64> = None;
        loop {
            match tokio::time::timeout_at(deadline, states.next()).await {
                Ok(Some(Ok((m, _)))) => {
                    let t = to_seconds(&m.header.stamp);
                    let moving = m
                        .velocity
                        .first()
                        .is_none_or(|v| v.is_nan() || v.abs() >= 0.02);
                    match (moving, still_since) {
                        (true, _) => still_since = None,
                        (false, None) => still_since = Some(t),
                        (false, Some(s)) if t - s >= 0.5 => break,
                        _ => {}
                    }
                }
                Ok(_) => continue,
                Err(_) => {
                    return Err(timeout(
                        "the arm to come to rest (is the plant bridge running?)",
                    ))
                }
            }
        }
    }
    // A request sent the instant the service is discovered can be lost: resend on silence.
    let reply = loop {
        let id = client
            .async_send_request(req.clone())
            .await
            .map_err(|e| NodeError::Runtime(format!("send request: {e:?}")))?;
        match tokio::time::timeout(Duration::from_secs(3), client.async_receive_response(id)).await
        {
            Ok(Ok(r)) => break r,
            Ok(Err(e)) => return Err(NodeError::Runtime(format!("reply: {e:?}"))),
            Err(_) if tokio::time::Instant::now() < deadline => continue,
            Err(_) => return Err(timeout("the planner's reply")),
        }
    };
    let mut out = Outcome {
        success: reply.success,
        message: reply.message.clone(),
        plan_id: reply.plan_id,
        cost: reply.cost,
        iterations: reply.iterations,
        solve_time: reply.solve_time,
        n_steps: reply.n_steps,
        pressure_min: f64::INFINITY,
        pressure_max: f64::NEG_INFINITY,
        ..Default::default()
    };
    if !reply.success {
        return Ok(out);
    }
    // The reply can overtake the trajectory sample: wait on the topic.
    let traj = loop {
        match tokio::time::timeout_at(deadline, trajs.next()).await {
            Ok(Some(Ok((t, _)))) if t.plan_id == reply.plan_id => break t,
            Ok(Some(_)) => continue,
            _ => return Err(timeout("the trajectory on the topic")),
        }
    };
    if cli.no_execute {
        return Ok(out);
    }
    out.executed = true;
    let times = PhaseTimes::of(&traj);
    let (start, end) = (times.start, times.end);
    // Watched after the plan: a swing-up's hold at the top, a swing's rest.
    let hold = cli.hold.unwrap_or(2.0);
    let target = traj.theta_ref.last().copied().unwrap_or(0.0);
    out.target = target;
    let mut scorer = Scorer::new(times, traj.theta_ref.clone());
    loop {
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => return Err(timeout("the execution to finish")),
            Some(Ok((c, _))) = pcmds.next() => {
                let t = to_seconds(&c.header.stamp);
                if c.plan_id == reply.plan_id && t >= start && t < end {
                    out.pressure_min = out.pressure_min.min(c.pressure);
                    out.pressure_max = out.pressure_max.max(c.pressure);
                    out.pressure_commands += 1;
                }
            }
            Some(Ok((c, _))) = mcmds.next() => {
                if c.plan_id == reply.plan_id {
                    scorer.motor(to_seconds(&c.header.stamp), c.torque);
                }
            }
            Some(Ok((p, _))) = pams.next() => scorer.pam(to_seconds(&p.header.stamp), p.torque),
            Some(Ok((m, _))) = states.next() => {
                let t = to_seconds(&m.header.stamp);
                let (Some(&theta), Some(&theta_dot)) = (m.position.first(), m.velocity.first()) else { continue };
                scorer.joint_state(t, theta, theta_dot);
                if t >= end && t < end + hold {
                    out.hold_max_abs_error = out.hold_max_abs_error.max((theta - target).abs());
                    out.hold_seconds = t - end;
                } else if t >= end + hold {
                    break;
                }
            }
        }
    }
    out.score = scorer.score();
    Ok(out)
}

fn main() -> std::process::ExitCode {
    // Our own options before --ros-args, ROS arguments after.
    let (own, ros) = RosArgs::split(std::env::args().collect());
    let cli = match Cli::try_parse_from(&own) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return std::process::ExitCode::from(e.exit_code() as u8);
        }
    };
    let ros = match ros {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let json = cli.json;
    let swing_up = matches!(cli.task, Task::SwingUp { .. });
    run_main(move || async move {
        let out = match run(cli, ros).await {
            Ok(out) => out,
            Err(e) => {
                // With --json a failure is still one JSON line, so scripts see why.
                if json {
                    let message = match &e {
                        NodeError::Config(m) | NodeError::Runtime(m) => m.clone(),
                    };
                    println!(
                        "{}",
                        serde_json::json!({"success": false, "error": true, "message": message})
                    );
                }
                return Err(e);
            }
        };
        if json {
            println!("{}", serde_json::to_string(&out).unwrap_or_default());
        } else if !out.success {
            println!("planner refused: {}", out.message);
        } else {
            println!("{}", out.message);
            let s = &out.score;
            if out.executed && !swing_up {
                println!(
                    "executed plan {}: {} samples of the task, closed-loop RMS tracking error {:.4} rad (max {:.4}), PAM share {:.1} %, pressure commands in [{:.3}, {:.3}] MPa, state at the task's end [{:.4} rad, {:.4} rad/s]",
                    out.plan_id, s.samples, s.rms_error, s.max_abs_error, 100.0 * s.pam_share, out.pressure_min, out.pressure_max, s.final_theta, s.final_theta_dot,
                );
                println!(
                    "  lead-in {:.1} s (motor peak {:.1} N m), end {:.1} s (motor peak {:.1} N m); at rest {:.2} s after the task; in the {:.1} s after the plan: speed <= {:.3} rad/s, moved <= {:.4} rad",
                    s.lead_in_seconds, s.lead_in_max_motor, s.end_seconds, s.end_max_motor, s.rest_after, s.after_seconds, s.after_max_speed, s.after_max_drift,
                );
            } else if out.executed {
                println!(
                    "executed plan {}: {} samples, final state [{:.4} rad, {:.4} rad/s] ({:+.4} rad from the target), PAM share {:.1} %, pressure commands in [{:.3}, {:.3}] MPa; then held {:.1} s within {:.4} rad of the target",
                    out.plan_id, s.samples, s.final_theta, s.final_theta_dot, s.final_theta - out.target, 100.0 * s.pam_share, out.pressure_min, out.pressure_max, out.hold_seconds, out.hold_max_abs_error
                );
            }
        }
        if out.success {
            Ok(())
        } else {
            Err(NodeError::Runtime(format!(
                "planner refused: {}",
                out.message
            )))
        }
    })
}
