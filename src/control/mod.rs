//! The controllers of the paper's Fig. 4, as plain ROS-free state machines the nodes wrap:
//!
//! - [`plan_following`]: which step of a planned trajectory holds at a time.
//! - [`pam`]: the PAM pressure converter, feed-forward by eq. (6) plus a PI loop on the PAM
//!   torque, with anti-windup.
//! - [`motor`]: the motor stabilizer, planned torque plus iLQG feedback, and an LQR about the
//!   upright that takes over near the top.
//! - [`step`]: one controller's step, plan arrival and following included, which the nodes
//!   and [`closed_loop`] both run, with the laws of [`laws`].

pub mod closed_loop;
pub mod laws;
pub mod motor;
pub mod pam;
pub mod plan_following;
mod plan_splice;
pub mod step;

pub use motor::{MotorController, MotorMode, MotorOutput, MotorSettings};
pub use pam::{PamController, PamDemand, PamPiGains, PressureOutput};
pub use plan_following::{PlanStep, PlannedTrajectory};
pub use plan_splice::{PlanFollower, Switch};
pub use step::{Arrival, ControllerStep, Sample, StepLaw};
