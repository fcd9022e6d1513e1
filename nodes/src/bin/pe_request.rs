//! `pe_request`: executes a task through the planner's `~/execute_task` action (or, with
//! `--no-execute`, only plans it through `~/plan`), waits for the trajectory on the topic,
//! watches the arm follow it, then prints the closed-loop tracking result: over the task's
//! steps (after the lead-in, before the controlled end), the motor peaks of the lead-in and
//! the end, how the arm came to rest (docs/model.md §12), and how the action ended.
//! `--cancel-after S` cancels the goal S seconds (plant time) into the plan: the planner
//! ends it through a controlled end (docs/model.md §13).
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
    /// Do not wait, before asking, until the arm is at rest (its angle within 0.01 rad for
    /// 0.5 s of plant time, `pe_hybrid::rest`), so that the plan starts from a still arm.
    #[arg(long, global = true)]
    no_settle: bool,
    /// Give up after this long [s] of wall time.
    #[arg(long, global = true, default_value_t = 120.0)]
    timeout: f64,
    /// Cancel the goal this long [s, plant time] after the plan's start.
    #[arg(long, global = true)]
    cancel_after: Option<f64>,
    /// Execute by receding horizon: the planner re-plans from the arm's state every
    /// cycle (its mpc.horizon and mpc.iterations parameters) instead of following the plan
    /// with its gains.
    #[arg(long, global = true)]
    mpc: bool,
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
    /// How the action ended ("completed", "canceled", ...; empty without one).
    end_reason: String,
    /// The plan that brought the arm to rest after a cancel (0: none).
    stop_plan_id: u64,
    /// The action's own result message.
    result_message: String,
}

impl Outcome {
    /// What the action's result says of how the goal ended and of its solve.
    fn take_result(&mut self, r: &ExecuteTaskResult) {
        self.message = r.message.clone();
        self.end_reason = r.end_reason.clone();
        self.stop_plan_id = r.stop_plan_id;
        self.cost = r.cost;
        self.iterations = r.iterations;
        self.solve_time = r.solve_time;
        self.result_message = r.message.clone();
    }
}

/// Calls `~/plan`, resending on silence (a request sent the instant the service is
/// discovered can be lost).
async fn call_plan(
    client: &ros2_client::Client<PlanTrajectoryRequest, PlanTrajectoryResponse>,
    req: &PlanTrajectoryRequest,
    deadline: tokio::time::Instant,
) -> Result<PlanTrajectoryResponse, NodeError> {
    loop {
        let id = client
            .async_send_request(req.clone())
            .await
            .map_err(|e| NodeError::Runtime(format!("send request: {e:?}")))?;
        // A plan to execute is asked for once: the planner solves it off its loop, and a
        // second request meanwhile would be refused as busy. One that is not executed is
        // asked again every 3 s until the deadline, in case the reply was lost to discovery.
        let wait = if req.execute {
            deadline.saturating_duration_since(tokio::time::Instant::now())
        } else {
            Duration::from_secs(3)
        };
        match tokio::time::timeout(wait, client.async_receive_response(id)).await {
            Ok(Ok(r)) => return Ok(r),
            Ok(Err(e)) => return Err(NodeError::Runtime(format!("reply: {e:?}"))),
            Err(_) if !req.execute && tokio::time::Instant::now() < deadline => continue,
            Err(_) => {
                return Err(NodeError::Runtime(
                    "timed out waiting for the planner's reply".into(),
                ))
            }
        }
    }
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
    let action = rn
        .action_client::<ExecuteTaskGoal, ExecuteTaskResult, ExecuteTaskFeedback>(
            topics::PLANNER_ACTION,
            &execute_task_action_type(),
        )
        .map_err(cfg)?;
    let traj_sub = rn
        .subscription::<HybridTrajectory>(topics::PLANNER_TRAJECTORY, qos::plans())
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
    // Where the planner says why it rejected a goal (ROS 2's goal response has no reason).
    let diag_sub = rn
        .subscription::<DiagnosticArray>("/diagnostics", qos::reliable(100))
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
        mpc: cli.mpc,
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
    let mut diags = Box::pin(diag_sub.async_stream());

    tokio::time::timeout_at(deadline, client.wait_for_service(&rn.node))
        .await
        .map_err(|_| timeout("the planner service"))?;
    if !cli.no_execute {
        tokio::time::timeout_at(deadline, async {
            action.goal_client().wait_for_service(&rn.node).await;
            action.result_client().wait_for_service(&rn.node).await;
            action.cancel_client().wait_for_service(&rn.node).await;
        })
        .await
        .map_err(|_| timeout("the planner's ~/execute_task action"))?;
    }
    if !cli.no_execute && !cli.no_settle {
        // From the angle, not the velocity: over the hardware path the encoder's quantization
        // alone puts more noise on a velocity than a threshold for rest allows.
        let mut rest = pe_hybrid::rest::RestDetector::default();
        loop {
            match tokio::time::timeout_at(deadline, states.next()).await {
                Ok(Some(Ok((m, _)))) => {
                    if let Some(&theta) = m.position.first() {
                        rest.push(to_seconds(&m.header.stamp), theta);
                    }
                    if rest.at_rest() {
                        break;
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
    let mut out = Outcome {
        pressure_min: f64::INFINITY,
        pressure_max: f64::NEG_INFINITY,
        ..Default::default()
    };
    let goal = ExecuteTaskGoal {
        task: req.task.clone(),
        preset: req.preset.clone(),
        frequency: req.frequency,
        amplitude: req.amplitude,
        offset: req.offset,
        duration: req.duration,
        target_angle: req.target_angle,
        mpc: req.mpc,
    };
    if cli.no_execute {
        let reply = call_plan(&client, &req, deadline).await?;
        out.success = reply.success;
        out.message = reply.message.clone();
        out.plan_id = reply.plan_id;
        out.cost = reply.cost;
        out.iterations = reply.iterations;
        out.solve_time = reply.solve_time;
        out.n_steps = reply.n_steps;
        if reply.success {
            loop {
                match tokio::time::timeout_at(deadline, trajs.next()).await {
                    Ok(Some(Ok((t, _)))) if t.plan_id == reply.plan_id => break,
                    Ok(Some(_)) => continue,
                    _ => return Err(timeout("the trajectory on the topic")),
                }
            }
        }
        return Ok(out);
    }
    // The goal. A request sent the instant a server is discovered can be lost, so the first
    // one waits a moment; a goal is not resent (a second one would be a second goal).
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (goal_id, accepted) = match tokio::time::timeout(
        Duration::from_secs(10).min(deadline - tokio::time::Instant::now()),
        action.async_send_goal(goal),
    )
    .await
    {
        Ok(Ok((id, r))) => (id, r.accepted),
        Ok(Err(e)) => return Err(NodeError::Runtime(format!("send goal: {e:?}"))),
        Err(_) => return Err(timeout("the planner's answer to the goal")),
    };
    if !accepted {
        // The planner's reason, from /diagnostics (it names the goal and the field).
        let gid = format!("{goal_id:?}");
        let reason =
            tokio::time::timeout(Duration::from_secs(2), async {
                while let Some(Ok((d, _))) = diags.next().await {
                    if let Some(st) = d.status.iter().find(|st| {
                        st.message.starts_with("rejected goal") && st.message.contains(&gid)
                    }) {
                        return Some(st.message.clone());
                    }
                }
                None
            })
            .await
            .ok()
            .flatten();
        out.message = reason.unwrap_or_else(|| {
            "the planner rejected the goal (its reason is on /rosout and /diagnostics)".into()
        });
        out.end_reason = "rejected".into();
        return Ok(out);
    }
    let mut result_fut = Box::pin(action.async_request_result(goal_id));
    let mut feedback = Box::pin(action.feedback_stream(goal_id));
    // The goal's plan: named by the feedback, then taken from the topic.
    let mut plan_id = 0;
    let mut seen: Vec<HybridTrajectory> = Vec::new();
    let traj = loop {
        if let Some(i) = seen
            .iter()
            .position(|t| plan_id != 0 && t.plan_id == plan_id)
        {
            break seen.swap_remove(i);
        }
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => return Err(timeout("the goal's trajectory")),
            r = &mut result_fut => {
                // Over before its plan was seen here (a short plan in lockstep): the result
                // is all there is.
                let (_, result) = r.map_err(|e| NodeError::Runtime(format!("result: {e:?}")))?;
                out.take_result(&result);
                out.success = result.success;
                out.executed = result.plan_id != 0;
                out.plan_id = result.plan_id;
                out.n_steps = result.n_steps;
                return Ok(out);
            }
            Some(Ok(f)) = feedback.next(), if plan_id == 0 => plan_id = f.plan_id,
            Some(Ok((t, _))) = trajs.next() => {
                seen.push(t);
                if seen.len() > 4 {
                    seen.remove(0);
                }
            }
        }
    };
    out.plan_id = traj.plan_id;
    out.n_steps = traj.len() as u32;
    out.executed = true;
    let times = PhaseTimes::of(&traj);
    let (start, end) = (times.start, times.end);
    // Watched after the plan: a swing-up's hold at the top, a swing's rest.
    let hold = cli.hold.unwrap_or(2.0);
    let target = traj.theta_ref.last().copied().unwrap_or(0.0);
    out.target = target;
    let mut scorer = Scorer::new(times, traj.theta_ref.clone());
    let cancel_at = cli.cancel_after.map(|s| start + s);
    let mut canceled = false;
    // Watched until the result has come and then `hold` more (plant time), at least to the
    // plan's end and `hold` after it.
    let mut watch_until: Option<f64> = None;
    let mut latest = start;
    let mut result: Option<ExecuteTaskResult> = None;
    loop {
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => return Err(timeout("the execution to finish")),
            r = &mut result_fut, if result.is_none() => {
                let (_, r) = r.map_err(|e| NodeError::Runtime(format!("result: {e:?}")))?;
                watch_until = Some(if r.end_reason == end_reason::COMPLETED { end + hold } else { latest + hold });
                result = Some(r);
            }
            Some(_) = feedback.next() => {}
            Some(Ok((c, _))) = pcmds.next() => {
                let t = to_seconds(&c.header.stamp);
                if c.plan_id == out.plan_id && t >= start && t < end {
                    out.pressure_min = out.pressure_min.min(c.pressure);
                    out.pressure_max = out.pressure_max.max(c.pressure);
                    out.pressure_commands += 1;
                }
            }
            Some(Ok((c, _))) = mcmds.next() => {
                if c.plan_id == out.plan_id {
                    scorer.motor(to_seconds(&c.header.stamp), c.torque);
                }
            }
            Some(Ok((p, _))) = pams.next() => scorer.pam(to_seconds(&p.header.stamp), p.torque),
            Some(Ok((m, _))) = states.next() => {
                let t = to_seconds(&m.header.stamp);
                latest = latest.max(t);
                let (Some(&theta), Some(&theta_dot)) = (m.position.first(), m.velocity.first()) else { continue };
                if cancel_at.is_some_and(|c| t >= c) && !canceled {
                    canceled = true;
                    let cancel = action.async_cancel_goal(goal_id, ros2_client::builtin_interfaces::Time::ZERO);
                    match tokio::time::timeout_at(deadline, cancel).await {
                        Ok(Ok(r)) => eprintln!("pe_request: cancel at t = {t:.3} s: {:?}", r.return_code),
                        Ok(Err(e)) => eprintln!("pe_request: cancel at t = {t:.3} s failed: {e:?}"),
                        Err(_) => return Err(timeout("the answer to the cancel")),
                    }
                }
                if !canceled {
                    scorer.joint_state(t, theta, theta_dot);
                    if t >= end && t < end + hold {
                        out.hold_max_abs_error = out.hold_max_abs_error.max((theta - target).abs());
                        out.hold_seconds = t - end;
                    }
                }
                if watch_until.is_some_and(|w| t >= w) {
                    break;
                }
            }
        }
    }
    let r = result.expect("the loop ends after the result");
    out.take_result(&r);
    out.success = r.success || (canceled && r.end_reason == end_reason::CANCELED);
    out.score = scorer.score();
    Ok(out)
}

fn main() -> std::process::ExitCode {
    // Our own options before --ros-args, ROS arguments after.
    let (own, ros) = RosArgs::split(std::env::args().collect());
    let cli = match pe_hybrid_nodes::cli::parse::<Cli>(&own) {
        Ok(c) => c,
        Err(code) => return code,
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
            println!(
                "not done ({}): {}",
                if out.end_reason.is_empty() {
                    "refused"
                } else {
                    &out.end_reason
                },
                out.message
            );
        } else {
            println!("{}", out.message);
            if out.end_reason == end_reason::CANCELED {
                println!(
                    "canceled as asked: plan {} brought the arm to rest",
                    out.stop_plan_id
                );
            }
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
                "{}: {}",
                if out.end_reason.is_empty() {
                    "planner refused"
                } else {
                    &out.end_reason
                },
                out.message
            )))
        }
    })
}
