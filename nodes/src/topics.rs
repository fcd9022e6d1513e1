//! The suite's topic and service names, relative to the node's namespace (`/pe_arm` by
//! default), in one place so every node and tool agrees; all remappable with `-r`.

/// The arm's one joint, as the URDF and the standard messages name it (the plant bridge's
/// `joint_name` parameter, default this).
pub const JOINT: &str = "knee";
/// `sensor_msgs/JointState` from the plant bridge.
pub const JOINT_STATES: &str = "joint_states";
/// `pe_hybrid_msgs/PamState` from the plant bridge.
pub const PAM_STATE: &str = "pam/state";
/// `pe_hybrid_msgs/HybridTrajectory` from the planner (its `~/trajectory`).
pub const PLANNER_TRAJECTORY: &str = "planner/trajectory";
/// The planner's `PlanTrajectory` service (its `~/plan`).
pub const PLANNER_SERVICE: &str = "planner/plan";
/// The planner's `ExecuteTask` action (its `~/execute_task`).
pub const PLANNER_ACTION: &str = "planner/execute_task";
/// The planner's `std_srvs/Trigger` stop (its `~/stop`).
pub const PLANNER_STOP: &str = "planner/stop";
/// `trajectory_msgs/JointTrajectory` from the planner (its `~/joint_trajectory`, transient
/// local): each plan in the standard layout.
pub const PLANNER_JOINT_TRAJECTORY: &str = "planner/joint_trajectory";
/// `control_msgs/JointTrajectoryControllerState` from the motor stabilizer (its
/// `~/controller_state`), as joint_trajectory_controller publishes it.
pub const CONTROLLER_STATE: &str = "motor_stabilizer/controller_state";
/// `std_msgs/String` (transient local) from the plant bridge: the arm's URDF.
pub const ROBOT_DESCRIPTION: &str = "/robot_description";
/// `tf2_msgs/TFMessage` from the plant bridge: the knee's transform.
pub const TF: &str = "/tf";
/// `pe_hybrid_msgs/PressureCommand` from the PAM converter.
pub const PRESSURE_COMMAND: &str = "pam/pressure_command";
/// `pe_hybrid_msgs/MotorCommand` from the motor stabilizer.
pub const MOTOR_COMMAND: &str = "motor/torque_command";
/// `std_msgs/String` (JSON of `pe_hybrid::suite::SuiteBlock`, transient local) from the plant
/// bridge: the model, rate and motor limit every node must share.
pub const SUITE: &str = "suite";

use crate::bag::codec::Kind;
use crate::bag::OfferedQos;
use crate::ros::qos::{PLAN_DEPTH, STREAM_DEPTH};

/// A topic the suite publishes, as a recorder sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuiteTopic {
    /// Relative to the suite's namespace, or absolute.
    pub name: &'static str,
    pub kind: Kind,
    /// What its publisher offers (see `ros::qos`).
    pub qos: OfferedQos,
    /// The history a recorder keeps for it: about 40 s at its nominal rate, so a burst (after
    /// a stall, or a `pe_bag play --fast`) is kept until taken. The DDS stack holds this many
    /// samples of the topic once it has seen them, taken or not, so a slow topic gets a small
    /// depth: memory that is full after a minute, not one that fills for an hour.
    pub recorder_depth: usize,
}

/// [`SuiteTopic::recorder_depth`] of the 250 Hz streams: 40 s.
const STREAM_RECORDER_DEPTH: usize = 10_000;

const STREAM: OfferedQos = OfferedQos {
    reliable: true,
    transient_local: false,
    depth: STREAM_DEPTH as u32,
};

/// Every topic the suite publishes: what the recorder records when given no list.
pub const SUITE_TOPICS: &[SuiteTopic] = &[
    SuiteTopic {
        name: JOINT_STATES,
        kind: Kind::JointState,
        qos: STREAM,
        recorder_depth: STREAM_RECORDER_DEPTH,
    },
    SuiteTopic {
        name: PAM_STATE,
        kind: Kind::PamState,
        qos: STREAM,
        recorder_depth: STREAM_RECORDER_DEPTH,
    },
    SuiteTopic {
        name: PRESSURE_COMMAND,
        kind: Kind::PressureCommand,
        qos: STREAM,
        recorder_depth: STREAM_RECORDER_DEPTH,
    },
    SuiteTopic {
        name: MOTOR_COMMAND,
        kind: Kind::MotorCommand,
        qos: STREAM,
        recorder_depth: STREAM_RECORDER_DEPTH,
    },
    SuiteTopic {
        name: PLANNER_TRAJECTORY,
        kind: Kind::HybridTrajectory,
        qos: OfferedQos {
            reliable: true,
            transient_local: true,
            depth: PLAN_DEPTH as u32,
        },
        recorder_depth: PLAN_DEPTH,
    },
    SuiteTopic {
        name: "/diagnostics",
        kind: Kind::DiagnosticArray,
        qos: OfferedQos {
            reliable: true,
            transient_local: false,
            depth: 10,
        },
        // Every node reports about 1-2 times a second, some 10 a second together: 100 s.
        recorder_depth: 1_000,
    },
    SuiteTopic {
        name: "/clock",
        kind: Kind::Clock,
        qos: OfferedQos {
            reliable: true,
            transient_local: false,
            depth: 1,
        },
        recorder_depth: STREAM_RECORDER_DEPTH,
    },
    SuiteTopic {
        name: ROBOT_DESCRIPTION,
        kind: Kind::StringMsg,
        qos: OfferedQos {
            reliable: true,
            transient_local: true,
            depth: 1,
        },
        recorder_depth: 1,
    },
    SuiteTopic {
        name: TF,
        kind: Kind::TFMessage,
        qos: OfferedQos {
            reliable: true,
            transient_local: false,
            depth: 100,
        },
        // 50 Hz: 40 s.
        recorder_depth: 2_000,
    },
];
