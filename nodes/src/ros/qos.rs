//! The QoS profiles of the suite's topics (all of them matchable by `ros2 bag record` and by
//! a default ROS 2 subscriber).

use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use std::time::Duration;

/// Reliable, volatile, keep last `depth`: states and commands (the ROS 2 default profile).
pub fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(20)),
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// The 250 Hz streams (states and commands): reliable, volatile, keep last 250, one second of
/// samples. A subscriber that stalls (a recorder writing to disk, a Python peer) is resent what
/// it missed within that second; one further behind is told by a GAP that the older samples
/// are gone (a KEEP_LAST writer keeps only its depth, so a lagging reader cannot grow its
/// memory). A controller reads the latest sample either way.
pub fn stream() -> QosProfile {
    reliable(STREAM_DEPTH)
}

/// History depth of [`stream`].
pub const STREAM_DEPTH: usize = 250;

/// Reliable, volatile, keep all: a writer that waits (`publish` returns `WouldBlock` after
/// 20 ms) while its slowest reliable reader has not acknowledged a full send window, and
/// never drops a sample that reader has not had. For `pe_bag play --fast`, which sends
/// faster than any [`stream`] depth lasts.
pub fn paced_by_readers() -> QosProfile {
    reliable(STREAM_DEPTH).history(History::KeepAll)
}

/// Reliable, transient local, keep last 1: the latest of a state (the suite block, the robot
/// description), for late subscribers.
pub fn latched() -> QosProfile {
    latched_depth(1)
}

/// Reliable, transient local, keep last `depth`.
pub fn latched_depth(depth: usize) -> QosProfile {
    reliable(depth).durability(Durability::TransientLocal)
}

/// The planned trajectories: reliable, transient local, keep last [`PLAN_DEPTH`]. A plan and
/// the policies or the controlled end published right after it all reach the controllers (a
/// writer keeps only its depth, whether or not its readers have acknowledged), and a late
/// controller gets the latest few in the order sent, the newest last.
pub fn plans() -> QosProfile {
    latched_depth(PLAN_DEPTH)
}

/// History depth of [`plans`].
pub const PLAN_DEPTH: usize = 4;

/// Services: reliable, volatile, keep last 10 (rmw's service default).
pub fn services() -> QosProfile {
    reliable(10)
}

/// An action's feedback topic, as rcl_action has it: reliable, volatile, depth 10.
pub fn action_feedback() -> QosProfile {
    reliable(10)
}

/// An action's status topic, as rcl_action has it: reliable, transient local, depth 1 (rclpy's
/// clients subscribe transient local: a volatile writer would never match them).
pub fn action_status() -> QosProfile {
    latched()
}

/// `/clock`: best effort, keep last 1, as rclcpp subscribes to it.
pub fn clock() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}
