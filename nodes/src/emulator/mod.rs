//! `pe_board_emulator`: a stand-in for the real arm's I/O board that speaks the UDP wire
//! protocol (docs/hardware-protocol.md) with the simulated arm behind its converters.
//!
//! - [`board`]: the board's logic without sockets (sim, calibration, watchdog, latches).
//! - [`link`]: fault injection on the network (loss, jitter, stalls, corruption, ...).
//! - [`run`]: the socket loop, real time or lockstep.
//! - [`log`]: the per-period JSON lines of `--log`.
//! - [`rng`]: the seeded uniform generator behind the fault injection.

pub mod board;
pub mod link;
pub mod log;
pub mod rng;
pub mod run;

pub use board::{Board, BoardConfig, BoardCounters, Outputs, Rejection};
pub use link::{Link, LinkConfig, LossDirection};
pub use run::{run, Controls, RunCounters, RunOptions};
