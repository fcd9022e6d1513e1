//! The controllers of the paper's Fig. 4, as plain ROS-free state machines the nodes wrap:
//!
//! - [`plan_following`]: which step of a planned trajectory holds at a time.
//! - [`pam`]: the PAM pressure converter, feed-forward by eq. (6) plus a PI loop on the PAM
//!   torque, with anti-windup.
//! - [`motor`]: the motor stabilizer, planned torque plus iLQG feedback, and an LQR about the
//!   upright that takes over near the top.

pub mod closed_loop;
pub mod motor;
pub mod pam;
pub mod plan_following;
mod plan_splice;

pub use motor::{MotorController, MotorMode, MotorOutput, MotorSettings};
pub use pam::{PamController, PamDemand, PamPiGains, PressureOutput};
pub use plan_following::{PlanStep, PlannedTrajectory};
pub use plan_splice::{PlanFollower, Switch};
