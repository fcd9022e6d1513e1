//! The suite's topic and service names, relative to the node's namespace (`/pe_arm` by
//! default), in one place so every node and tool agrees; all remappable with `-r`.

/// `sensor_msgs/JointState` from the plant bridge.
pub const JOINT_STATES: &str = "joint_states";
/// `pe_hybrid_msgs/PamState` from the plant bridge.
pub const PAM_STATE: &str = "pam/state";
/// `pe_hybrid_msgs/HybridTrajectory` from the planner (its `~/trajectory`).
pub const PLANNER_TRAJECTORY: &str = "planner/trajectory";
/// The planner's `PlanTrajectory` service (its `~/plan`).
pub const PLANNER_SERVICE: &str = "planner/plan";
/// `pe_hybrid_msgs/PressureCommand` from the PAM converter.
pub const PRESSURE_COMMAND: &str = "pam/pressure_command";
/// `pe_hybrid_msgs/MotorCommand` from the motor stabilizer.
pub const MOTOR_COMMAND: &str = "motor/torque_command";
