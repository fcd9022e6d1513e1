//! The one plant interface that the simulated arm and the hardware bridge share
//! (read -> update -> write, as ros2_control's hardware interface).
//!
//! - [`sim`]: the simulated arm (forward PAM model, valve lag, motor, gravity, friction).
//! - [`noise`]: a seeded Gaussian source for sensor noise.

pub mod noise;
pub mod sim;

pub use sim::{SimConfig, SimPlant, TorquePulse};

/// What the controllers send to the arm each period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Regulator pressure command [MPa].
    pub pressure: f64,
    /// Motor torque command [N m].
    pub motor_torque: f64,
}

impl Command {
    /// The safe command: PAM vented, motor off.
    pub const SAFE: Command = Command {
        pressure: 0.0,
        motor_torque: 0.0,
    };
}

/// What the arm's sensors report.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Plant time [s].
    pub time: f64,
    /// Joint angle [rad] (encoder).
    pub theta: f64,
    /// Joint velocity [rad/s].
    pub theta_dot: f64,
    /// Measured PAM pressure [MPa].
    pub pressure: f64,
    /// The pressure last commanded [MPa] (after clamping to the regulator range).
    pub pressure_command: f64,
    /// Wire force [N] (load cell).
    pub force: f64,
    /// PAM torque delivered to the joint [N m]: r times the load cell's force.
    pub pam_torque: f64,
    /// Motor torque applied [N m] (after the motor limit).
    pub motor_torque: f64,
    /// Geometric PAM contraction alpha [-].
    pub contraction: f64,
}

impl Measurement {
    /// The total actuator torque at the joint [N m].
    pub fn total_torque(&self) -> f64 {
        self.pam_torque + self.motor_torque
    }
}

/// A plant failure (hardware link down, a non-finite command, ...).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("command field `{field}` = {value} is not finite; not applied")]
    NonFiniteCommand { field: &'static str, value: f64 },
    #[error("time step {0} s must be finite and > 0")]
    BadTimeStep(f64),
    #[error("plant link: {0}")]
    Link(String),
}

/// A plant the bridge drives: a simulation or the real arm.
pub trait Plant {
    /// The latest sensor readings.
    fn read(&mut self) -> Result<Measurement, PlantError>;
    /// Applies a command (held until the next write).
    fn write(&mut self, command: &Command) -> Result<(), PlantError>;
    /// Lets `dt` seconds of plant time pass: a simulation integrates, hardware waits.
    fn advance(&mut self, dt: f64) -> Result<(), PlantError>;
}
