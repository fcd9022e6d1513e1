//! Rust mirror of the `pe_hybrid_msgs` ROS 2 interface package (`msg/`, `srv/` beside this
//! crate are the source of truth), and of the standard messages the suite uses
//! (`std_msgs/Header`, `sensor_msgs/JointState`, `rosgraph_msgs/Clock`,
//! `diagnostic_msgs/DiagnosticArray`, `std_srvs/Trigger`, `lifecycle_msgs` in
//! [`lifecycle`], and `trajectory_msgs`, `control_msgs` and `tf2_msgs` in [`motion`]). Every struct matches its .msg field for field, in
//! order, so serde's CDR encoding is the ROS 2 wire format.

pub mod execute_task;
pub mod lifecycle;
pub mod motion;
pub mod pe;
pub mod standard;

pub use execute_task::{
    end_reason, execute_task_action_type, EndReason, ExecuteTaskFeedback, ExecuteTaskGoal,
    ExecuteTaskResult, ExecutionPhase,
};
pub use motion::{
    JointTrajectory, JointTrajectoryControllerState, JointTrajectoryPoint, TFMessage,
    TransformStamped,
};
pub use pe::{
    HybridTrajectory, MotorCommand, PamState, PlanTrajectoryRequest, PlanTrajectoryResponse,
    PressureCommand,
};
pub use ros2_client::builtin_interfaces::Time;
pub use standard::{
    trigger_service_type, Clock, DiagnosticArray, DiagnosticStatus, Header, JointState, KeyValue,
    StringMsg, TriggerRequest, TriggerResponse,
};

/// A ROS 2 interface type: its package and name, for `MessageTypeName::new(PACKAGE, NAME)`.
pub trait RosType {
    const PACKAGE: &'static str;
    const NAME: &'static str;

    /// `ros2_client`'s type name.
    fn type_name() -> ros2_client::MessageTypeName {
        ros2_client::MessageTypeName::new(Self::PACKAGE, Self::NAME)
    }
}

macro_rules! ros_type {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl $crate::RosType for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
        impl ros2_client::Message for $t {}
    };
}
pub(crate) use ros_type;

/// The service type of `srv/PlanTrajectory.srv`.
pub fn plan_trajectory_service_type() -> ros2_client::ServiceTypeName {
    ros2_client::ServiceTypeName::new("pe_hybrid_msgs", "PlanTrajectory")
}
