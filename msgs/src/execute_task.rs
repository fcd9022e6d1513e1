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

/// Why an execution ended: [`ExecuteTaskResult::end_reason`] holds its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EndReason {
    Completed,
    Canceled,
    Stopped,
    Preempted,
    Aborted,
}

impl EndReason {
    /// The name the result carries.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Canceled => "canceled",
            Self::Stopped => "stopped",
            Self::Preempted => "preempted",
            Self::Aborted => "aborted",
        }
    }
}

impl std::fmt::Display for EndReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl From<EndReason> for String {
    fn from(r: EndReason) -> String {
        r.as_str().to_string()
    }
}

/// The names of [`EndReason`], as a client compares [`ExecuteTaskResult::end_reason`].
pub mod end_reason {
    use super::EndReason;
    pub const COMPLETED: &str = EndReason::Completed.as_str();
    pub const CANCELED: &str = EndReason::Canceled.as_str();
    pub const STOPPED: &str = EndReason::Stopped.as_str();
    pub const PREEMPTED: &str = EndReason::Preempted.as_str();
    pub const ABORTED: &str = EndReason::Aborted.as_str();
}

/// The phase of an execution, as [`ExecuteTaskFeedback::phase`] names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExecutionPhase {
    /// A goal waits for the arm to come to rest before it is planned.
    WaitingForRest,
    LeadIn,
    Tracking,
    /// The plan's own controlled end.
    End,
    /// Holding the plan's last state.
    Hold,
    /// A controlled end after a cancel, a stop or a preemption.
    Stopping,
    /// The plans are over; waiting for the arm to settle.
    Settling,
    Done,
}

impl ExecutionPhase {
    /// The name the feedback carries.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::WaitingForRest => "waiting_for_rest",
            Self::LeadIn => "lead_in",
            Self::Tracking => "tracking",
            Self::End => "end",
            Self::Hold => "hold",
            Self::Stopping => "stopping",
            Self::Settling => "settling",
            Self::Done => "done",
        }
    }
}

impl From<ExecutionPhase> for String {
    fn from(p: ExecutionPhase) -> String {
        p.as_str().to_string()
    }
}
