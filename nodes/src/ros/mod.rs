//! The ROS plumbing every node shares: the `--ros-args` grammar, parameter files and typed
//! parameters, name resolution, the environment conventions, QoS profiles, logging,
//! diagnostics and the managed-node (lifecycle) interface. Nothing here knows about the arm.

pub mod args;
pub mod dds_log;
pub mod diagnostics;
pub mod env;
pub mod heap;
pub mod lifecycle;
pub mod names;
pub mod params;
pub mod qos;
pub mod realtime;
pub mod runtime;
pub mod time;

pub use lifecycle::{LifecycleRequest, LifecycleServer};
pub use runtime::{Logger, RosNode};
