//! `pe_request`: asks the planner for a trajectory through its service, waits for it on the
//! trajectory topic, and (with `--execute`, the default) watches the arm follow it, then
//! prints the closed-loop tracking result.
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
    /// After the plan ends, keep watching this long [s] (swing-up default 2).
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
    samples: usize,
    rms_error: f64,
    max_abs_error: f64,
    pressure_min: f64,
    pressure_max: f64,
    pressure_commands: usize,
    final_theta: f64,
    final_theta_dot: f64,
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
    rn.spin().map_err(cfg)?;
    let (task, is_swing_up) = match &cli.task {
        Task::Swing { .. } => ("swing", false),
        Task::SwingUp { .. } => ("swing_up", true),
        Task::Excite { .. } => ("excite", false),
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
    let start = to_seconds(&traj.header.stamp);
    let end = start + traj.len() as f64 * traj.dt;
    let hold = cli.hold.unwrap_or(if is_swing_up { 2.0 } else { 0.0 });
    let target = traj.theta_ref.last().copied().unwrap_or(0.0);
    out.target = target;
    let mut sum2 = 0.0;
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
            Some(Ok((m, _))) = states.next() => {
                let t = to_seconds(&m.header.stamp);
                let (Some(&theta), Some(&theta_dot)) = (m.position.first(), m.velocity.first()) else { continue };
                if t >= start && t < end {
                    let k = (((t - start) / traj.dt) + 1e-6).floor() as usize;
                    if let Some(r) = traj.theta_ref.get(k) {
                        let e = theta - r;
                        sum2 += e * e;
                        out.max_abs_error = out.max_abs_error.max(e.abs());
                        out.samples += 1;
                    }
                    out.final_theta = theta;
                    out.final_theta_dot = theta_dot;
                } else if t >= end && t < end + hold {
                    out.hold_max_abs_error = out.hold_max_abs_error.max((theta - target).abs());
                    out.hold_seconds = t - end;
                } else if t >= end + hold {
                    break;
                }
            }
        }
    }
    out.rms_error = if out.samples > 0 {
        (sum2 / out.samples as f64).sqrt()
    } else {
        f64::NAN
    };
    Ok(out)
}

fn main() -> std::process::ExitCode {
    // Our own options before --ros-args, ROS arguments after.
    let (own, ros) = RosArgs::split(std::env::args().collect());
    let cli = match Cli::try_parse_from(&own) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return std::process::ExitCode::from(2);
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
            if out.executed && !swing_up {
                println!(
                    "executed plan {}: {} samples, closed-loop RMS tracking error {:.4} rad (max {:.4}), pressure commands in [{:.3}, {:.3}] MPa, final state [{:.4} rad, {:.4} rad/s]",
                    out.plan_id, out.samples, out.rms_error, out.max_abs_error, out.pressure_min, out.pressure_max, out.final_theta, out.final_theta_dot,
                );
            } else if out.executed {
                println!(
                    "executed plan {}: {} samples, final state [{:.4} rad, {:.4} rad/s] ({:+.4} rad from the target), pressure commands in [{:.3}, {:.3}] MPa; then held {:.1} s within {:.4} rad of the target",
                    out.plan_id, out.samples, out.final_theta, out.final_theta_dot, out.final_theta - out.target, out.pressure_min, out.pressure_max, out.hold_seconds, out.hold_max_abs_error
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
