//! The one plant seam of the bridge: a [`PlantDriver`] owns the plant's clock (the
//! simulation paces itself, in real time or lockstep; the board's sensor packets clock the
//! hardware loop), hands out samples and applies the safety layer's decisions.
//!
//! - [`sim`]: the simulated arm ([`SimDriver`]).
//! - [`udp`]: the real arm's I/O board over UDP ([`UdpDriver`]).

pub mod sim;
pub mod udp;

pub use sim::SimDriver;
pub use udp::UdpDriver;

use pe_hybrid::hardware::frontend::LinkCounters;
use pe_hybrid::plant::{Measurement, PlantError};
use pe_hybrid::safety::{Decision, SensorSnapshot};

/// One sample of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub measurement: Measurement,
    pub snapshot: SensorSnapshot,
}

/// A plant the bridge drives.
#[allow(async_fn_in_trait)] // the bridge runs on a current-thread runtime: no Send needed
pub trait PlantDriver {
    /// Waits until the next sample is due. Cancel-safe: used inside `select!`.
    async fn wait(&mut self) -> Result<(), PlantError>;
    /// The sample that `wait` announced (the simulation advances one period first).
    fn sample(&mut self) -> Result<Sample, PlantError>;
    /// Applies the decision for the latest sample.
    fn apply(&mut self, decision: &Decision) -> Result<(), PlantError>;
    /// Called when no sample came for a while: the hardware link announces itself again (a
    /// restarted board learns where to send), the simulation does nothing.
    fn keepalive(&mut self) {}
    /// The link's counters, for a hardware link.
    fn link_counters(&self) -> Option<LinkCounters> {
        None
    }
    /// Whether samples come over a link that can fail (hardware): only then does a gap in
    /// them mean a dead link (`safety.sensor_timeout`). A simulation in this process never
    /// loses a sample; a gap there is this process stalling.
    fn has_link(&self) -> bool {
        false
    }
    /// Whether the bridge paces the plant (lockstep simulation): the next sample then comes
    /// only once the commands are in.
    fn lockstep(&self) -> bool {
        false
    }
    /// One line for the log.
    fn describe(&self) -> String;
}
