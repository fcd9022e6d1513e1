//! Receding-horizon iLQG (model-predictive control, docs/model.md §15), as mujoco_mpc runs it:
//! every cycle re-solves a window of H seconds from the newest measured state, warm-started
//! from the last policy moved along by the time that has passed (the time shift), with a
//! fixed iteration budget, and hands the controllers the new policy: feed-forward, gains,
//! the states they belong to, and the time span they cover.
//!
//! - [`settings`]: the horizon and the iteration budget, validated.
//! - [`receding`]: [`Mpc`], one task's planning loop without clocks or middleware; the
//!   caller decides when a cycle runs (the closed loop every step, the planner node on each
//!   new joint state).

pub mod receding;
pub mod settings;

pub use receding::{Mpc, MpcCycle, MpcError};
pub use settings::{MpcSettings, MpcSettingsError};
