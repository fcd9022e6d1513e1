//! pe_hybrid's command-line tools and ROS 2 nodes: thin adapters around the `pe_hybrid` core.
//!
//! - [`report`]: what a plan writes for a person: CSV, JSON summary, plots.
//! - [`ros`]: the ROS plumbing every node shares.

pub mod bag;
pub mod cli;
pub mod convert;
pub mod emulator;
#[doc(hidden)]
pub mod fuzz_targets;
pub mod launch;
pub mod nodes;
pub mod plant_link;
pub mod report;
pub mod ros;
pub mod topics;
