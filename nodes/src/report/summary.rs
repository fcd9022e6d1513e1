//! `summary.json`: the task, the preset, and the plan's figures of merit.

use super::ReportError;
use pe_hybrid::plan::Plan;
use pe_hybrid::task::{Actuators, TaskKind};
use serde_json::{json, Value};
use std::path::Path;

/// The summary as JSON.
pub fn render(plan: &Plan, preset: &str, actuators: Actuators) -> Value {
    let m = &plan.metrics;
    let task = match plan.spec.kind {
        TaskKind::Swing {
            frequency,
            amplitude,
            offset,
        } => json!({"frequency": frequency, "amplitude": amplitude, "offset": offset}),
        TaskKind::SwingUp {
            target_angle,
            target_velocity,
        } => json!({"target_angle": target_angle, "target_velocity": target_velocity}),
        TaskKind::Stop { fade } => json!({"fade": fade.map(|f| json!({
            "frequency": f.frequency, "amplitude": f.amplitude, "offset": f.offset,
            "task_time": f.task_time}))}),
    };
    json!({
        "task": plan.task_name(),
        "preset": preset,
        "actuators": actuators,
        "n_steps": plan.solution.controls.len(),
        "dt": plan.dt,
        "duration": plan.spec.duration,
        "cost": m.cost,
        "iterations": m.iterations,
        "solve_ms": m.solve_ms,
        "stop_reason": m.stop,
        "converged": m.stop.converged(),
        "rms_error": m.rms_error,
        "pam_share": m.pam_share,
        "final_state": m.final_state,
        "final_angle_error": m.final_angle_error,
        "final_velocity_error": m.final_velocity_error,
        "peak_motor_torque": m.peak_motor_torque,
        "peak_pam_torque": m.peak_pam_torque,
        "motor_limit": plan.spec.motor_limit,
        "weights": plan.spec.weights,
        "parameters": task,
    })
}

/// Writes `summary.json`.
pub fn write(
    path: &Path,
    plan: &Plan,
    preset: &str,
    actuators: Actuators,
) -> Result<(), ReportError> {
    let text = serde_json::to_string_pretty(&render(plan, preset, actuators))
        .expect("JSON values serialize");
    std::fs::write(path, text + "\n").map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}
