//! # pe_hybrid: the ROS-free core of the pneumatic-electric hybrid actuator suite
//!
//! This crate holds everything that is mathematics: the arm and PAM model of
//! "Modeling and Control of A Pneumatic-Electric Hybrid System" (`docs/model.md` states
//! every equation the code implements; see [`model`]), the swing and swing-up costs
//! ([`cost`]), a control-limited iLQG solver ([`ilqg`]), an infinite-horizon LQR ([`lqr`]), the plant
//! interface that the simulator and the hardware bridge share ([`plant`]), and the named
//! task presets ([`preset`]), and the identification of the model from recorded runs
//! ([`identify`]). It knows nothing of ROS or DDS: the nodes in `nodes/` are thin
//! adapters around it.
//!
//! Units are SI everywhere (angles in radians, pressures in MPa, torques in N m).

pub mod admission;
pub mod control;
pub mod cost;
#[doc(hidden)]
pub mod fuzz_targets;
pub mod hardware;
pub mod identify;
pub mod ilqg;
pub mod lifecycle;
pub mod lqr;
pub mod model;
pub mod mpc;
pub mod phases;
pub mod plan;
pub mod plant;
pub mod preset;
pub mod q_expansion;
pub mod rest;
pub mod safety;
pub mod stopping;
pub mod suite;
pub mod task;
pub mod urdf;

pub use model::{Control, State};
