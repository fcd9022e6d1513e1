//! `pe_hybrid_msgs`: mirrors of `msg/*.msg` and `srv/*.srv`, field for field.

use crate::ros_type;
use crate::standard::Header;
use serde::{Deserialize, Serialize};

/// `pe_hybrid_msgs/msg/HybridTrajectory`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HybridTrajectory {
    pub header: Header,
    pub plan_id: u64,
    pub dt: f64,
    pub t: Vec<f64>,
    pub theta: Vec<f64>,
    pub theta_dot: Vec<f64>,
    pub tau_pam: Vec<f64>,
    pub u_pam: Vec<f64>,
    pub tau_motor: Vec<f64>,
    pub theta_ref: Vec<f64>,
    pub theta_dot_ref: Vec<f64>,
    pub feedback_gains: Vec<f64>,
    /// Steps `[0, tracking_start)` are the lead-in.
    pub tracking_start: u32,
    /// Steps `[tracking_end, N)` are the controlled end.
    pub tracking_end: u32,
    /// |tau_m| in the lead-in and the end [N m]; 0 = none.
    pub gentle_motor_limit: f64,
    /// After step N-1 the controllers keep holding its state.
    pub hold_at_end: bool,
}
ros_type!(HybridTrajectory, "pe_hybrid_msgs", "HybridTrajectory");

impl HybridTrajectory {
    /// N, the number of steps.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether it has no steps.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Checks that every array has N entries (6 N gains), dt > 0 and every value is finite;
    /// names the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.t.len();
        if n == 0 {
            return Err("empty trajectory (t has no entries)".into());
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(format!("dt = {} must be finite and > 0", self.dt));
        }
        let fields: [(&str, &Vec<f64>, usize); 9] = [
            ("t", &self.t, n),
            ("theta", &self.theta, n),
            ("theta_dot", &self.theta_dot, n),
            ("tau_pam", &self.tau_pam, n),
            ("u_pam", &self.u_pam, n),
            ("tau_motor", &self.tau_motor, n),
            ("theta_ref", &self.theta_ref, n),
            ("theta_dot_ref", &self.theta_dot_ref, n),
            ("feedback_gains", &self.feedback_gains, 6 * n),
        ];
        for (name, v, want) in fields {
            if v.len() != want {
                return Err(format!("{name} has {} entries, expected {want}", v.len()));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(format!("{name}[{i}] = {} is not finite", v[i]));
            }
        }
        let (start, end) = (self.tracking_start as usize, self.tracking_end as usize);
        if start > end || end > n {
            return Err(format!(
                "tracking_start = {start} and tracking_end = {end} must satisfy 0 <= start <= end <= N = {n}"
            ));
        }
        if !(self.gentle_motor_limit.is_finite() && self.gentle_motor_limit >= 0.0) {
            return Err(format!(
                "gentle_motor_limit = {} must be finite and >= 0 (0 = none)",
                self.gentle_motor_limit
            ));
        }
        Ok(())
    }
}

/// `pe_hybrid_msgs/msg/PamState`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PamState {
    pub header: Header,
    pub pressure: f64,
    pub pressure_command: f64,
    pub force: f64,
    pub torque: f64,
    pub contraction: f64,
}
ros_type!(PamState, "pe_hybrid_msgs", "PamState");

/// `pe_hybrid_msgs/msg/PressureCommand`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PressureCommand {
    pub header: Header,
    pub plan_id: u64,
    pub pressure: f64,
    pub feedforward: f64,
    pub correction: f64,
    pub desired_torque: f64,
    pub saturated: bool,
}
ros_type!(PressureCommand, "pe_hybrid_msgs", "PressureCommand");

/// `pe_hybrid_msgs/msg/MotorCommand`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotorCommand {
    pub header: Header,
    pub plan_id: u64,
    pub torque: f64,
    pub feedforward: f64,
    pub feedback: f64,
    pub mode: u8,
    pub saturated: bool,
}
ros_type!(MotorCommand, "pe_hybrid_msgs", "MotorCommand");

impl MotorCommand {
    pub const MODE_SAFE: u8 = 0;
    pub const MODE_PLAN: u8 = 1;
    pub const MODE_LQR: u8 = 2;
}

/// `pe_hybrid_msgs/srv/PlanTrajectory` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct PlanTrajectoryRequest {
    pub task: String,
    pub preset: String,
    pub frequency: f64,
    pub amplitude: f64,
    pub offset: f64,
    pub duration: f64,
    pub target_angle: f64,
    pub execute: bool,
    /// Execute by receding horizon (needs `execute`).
    pub mpc: bool,
}
ros_type!(
    PlanTrajectoryRequest,
    "pe_hybrid_msgs",
    "PlanTrajectory_Request"
);

/// `pe_hybrid_msgs/srv/PlanTrajectory` response (small and bounded: the trajectory goes out
/// on the topic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct PlanTrajectoryResponse {
    pub success: bool,
    pub message: String,
    pub plan_id: u64,
    pub cost: f64,
    pub iterations: u32,
    pub solve_time: f64,
    pub n_steps: u32,
}
ros_type!(
    PlanTrajectoryResponse,
    "pe_hybrid_msgs",
    "PlanTrajectory_Response"
);
