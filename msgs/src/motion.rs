//! The standard motion messages the suite publishes beside its own: `trajectory_msgs`
//! (the plan as a `JointTrajectory`), `control_msgs/msg/JointTrajectoryControllerState` (as
//! joint_trajectory_controller publishes it on `~/controller_state`; the layout of
//! control_msgs 4.x-5.x, Humble and Jazzy, deprecated `desired`/`actual` included), and
//! `tf2_msgs/msg/TFMessage` with the `geometry_msgs` it holds. Field for field.

use crate::ros_type;
use crate::standard::Header;
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}
ros_type!(Duration, "builtin_interfaces", "Duration");

impl Duration {
    /// From seconds (>= 0), rounded to the nanosecond.
    pub fn from_secs(s: f64) -> Self {
        let ns = (s.max(0.0) * 1e9).round() as i64;
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn as_secs(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

/// `trajectory_msgs/msg/JointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct JointTrajectoryPoint {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub accelerations: Vec<f64>,
    pub effort: Vec<f64>,
    pub time_from_start: Duration,
}
ros_type!(
    JointTrajectoryPoint,
    "trajectory_msgs",
    "JointTrajectoryPoint"
);

/// `trajectory_msgs/msg/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub points: Vec<JointTrajectoryPoint>,
}
ros_type!(JointTrajectory, "trajectory_msgs", "JointTrajectory");

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_type!(Vector3, "geometry_msgs", "Vector3");

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}
ros_type!(Quaternion, "geometry_msgs", "Quaternion");

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}
ros_type!(Transform, "geometry_msgs", "Transform");

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}
ros_type!(Twist, "geometry_msgs", "Twist");

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}
ros_type!(TransformStamped, "geometry_msgs", "TransformStamped");

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}
ros_type!(TFMessage, "tf2_msgs", "TFMessage");

/// `trajectory_msgs/msg/MultiDOFJointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MultiDOFJointTrajectoryPoint {
    pub transforms: Vec<Transform>,
    pub velocities: Vec<Twist>,
    pub accelerations: Vec<Twist>,
    pub time_from_start: Duration,
}
ros_type!(
    MultiDOFJointTrajectoryPoint,
    "trajectory_msgs",
    "MultiDOFJointTrajectoryPoint"
);

/// `control_msgs/msg/JointTrajectoryControllerState` (control_msgs 4.x-5.x).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectoryControllerState {
    pub header: Header,
    pub joint_names: Vec<String>,
    pub reference: JointTrajectoryPoint,
    pub feedback: JointTrajectoryPoint,
    pub error: JointTrajectoryPoint,
    pub output: JointTrajectoryPoint,
    /// Deprecated in control_msgs: the same as `reference`.
    pub desired: JointTrajectoryPoint,
    /// Deprecated in control_msgs: the same as `feedback`.
    pub actual: JointTrajectoryPoint,
    pub multi_dof_joint_names: Vec<String>,
    pub multi_dof_reference: MultiDOFJointTrajectoryPoint,
    pub multi_dof_feedback: MultiDOFJointTrajectoryPoint,
    pub multi_dof_error: MultiDOFJointTrajectoryPoint,
    pub multi_dof_output: MultiDOFJointTrajectoryPoint,
    pub multi_dof_desired: MultiDOFJointTrajectoryPoint,
    pub multi_dof_actual: MultiDOFJointTrajectoryPoint,
}
ros_type!(
    JointTrajectoryControllerState,
    "control_msgs",
    "JointTrajectoryControllerState"
);
