//! A launcher for systems without ROS 2: reads the ROS 2 YAML launch format (the subset the
//! suite's launch files use), starts each node as its own process with its parameters,
//! prefixes and forwards their output, restarts the ones marked `respawn`, and on Ctrl-C
//! (or SIGTERM) stops them all: SIGINT, then SIGKILL after a grace period.

pub mod ament;
pub mod file;
pub mod supervisor;

pub use file::{LaunchFile, NodeSpec};
