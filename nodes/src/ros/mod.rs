//! The ROS plumbing every node shares: the `--ros-args` grammar, parameter files and typed
//! parameters, name resolution, the environment conventions, QoS profiles, logging and
//! diagnostics. Nothing here knows about the arm.

pub mod args;
pub mod diagnostics;
pub mod env;
pub mod names;
pub mod params;
pub mod qos;
pub mod runtime;
pub mod time;

pub use runtime::{Logger, RosNode};
