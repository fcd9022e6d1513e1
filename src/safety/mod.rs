//! The bridge's safety layer, independent of the controllers: a sans-IO state machine that
//! takes (time, sensor snapshot, offered commands) and returns what the actuators may do.
//!
//! - [`config`]: the limits and timeouts ([`SafetyConfig`]), typed and validated.
//! - [`guard`]: [`Guard`], command arbitration (freshness, `safe_together`), the limits, rate
//!   limits, the joint-angle rule, the latched faults and the enable state.
//! - [`status`]: what the guard says about itself ([`GuardStatus`]), compared step to step so
//!   the node formats a diagnostic only when it changes.
//!
//! Time is an input everywhere: the guard never reads a clock.

pub mod config;
pub mod guard;
pub mod status;

pub use config::SafetyConfig;
pub use guard::{Decision, Guard, Offer, Refusal, SensorSnapshot};
pub use status::{Fault, GuardStatus, Limited, Mode};
