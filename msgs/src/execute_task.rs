//! `pe_hybrid_msgs/action/ExecuteTask` (`action/ExecuteTask.action`): its goal, result and
//! feedback, field for field. ros2-client wraps them in the action's service and topic types
//! (`ExecuteTask_SendGoal_Request`, `ExecuteTask_FeedbackMessage`, ...).

use crate::ros_type;
use serde::{Deserialize, Serialize};

/// The goal: the plan request's fields, always executed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ExecuteTaskGoal {
    pub task: String,
    pub preset: String,
    pub frequency: f64,
    pub amplitude: f64,
    pub offset: f64,
    pub duration: f64,
    pub target_angle: f64,
    /// Execute by receding horizon.
    pub mpc: bool,
}
ros_type!(ExecuteTaskGoal, "pe_hybrid_msgs", "ExecuteTask_Goal");

/// The result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ExecuteTaskResult {
    pub success: bool,
    pub end_reason: String,
    pub message: String,
    pub plan_id: u64,
    pub stop_plan_id: u64,
    pub cost: f64,
    pub iterations: u32,
    pub solve_time: f64,
    pub n_steps: u32,
    pub samples: u32,
    pub rms_error: f64,
    pub max_abs_error: f64,
    pub pam_share: f64,
    pub final_theta: f64,
    pub final_theta_dot: f64,
    pub lead_in_max_motor: f64,
    pub task_max_motor: f64,
    pub end_max_motor: f64,
    pub rest_after: f64,
}
ros_type!(ExecuteTaskResult, "pe_hybrid_msgs", "ExecuteTask_Result");

/// The feedback.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct ExecuteTaskFeedback {
    pub phase: String,
    pub progress: f64,
    pub time: f64,
    pub theta: f64,
    pub theta_ref: f64,
    pub tracking_error: f64,
    pub rms_error: f64,
    pub pam_share: f64,
    pub plan_id: u64,
}
ros_type!(
    ExecuteTaskFeedback,
    "pe_hybrid_msgs",
    "ExecuteTask_Feedback"
);

/// The action type of `action/ExecuteTask.action`.
pub fn execute_task_action_type() -> ros2_client::ActionTypeName {
    ros2_client::ActionTypeName::new("pe_hybrid_msgs", "ExecuteTask")
}

/// Why an execution ended ([`ExecuteTaskResult::end_reason`]).
pub mod end_reason {
    pub const COMPLETED: &str = "completed";
    pub const CANCELED: &str = "canceled";
    pub const STOPPED: &str = "stopped";
    pub const PREEMPTED: &str = "preempted";
    pub const ABORTED: &str = "aborted";
}
