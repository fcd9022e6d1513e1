//! What the guard says about itself: a small `Copy` value the node compares step to step,
//! formatting a diagnostic only when it changes.

use std::fmt;

/// A fault that latches: outputs stay safe until it is cleared by an explicit request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// No valid sensor sample for `sensor_timeout`.
    SensorTimeout,
    /// The e-stop input is (or was) pressed.
    EStop,
    /// The board reported fault bits (the board's own encoding).
    Board(u32),
    /// The board restarted (its sequence numbers began again).
    BoardRebooted,
    /// |theta_dot| exceeded `velocity_limit`.
    OverVelocity,
    /// The link to the plant failed (a socket error, a plant that refused a command).
    Link,
    /// The joint went past its range by `range_fault_margin`.
    JointRange,
    /// A sensor sample whose angle is not a number: nothing can be judged from it.
    InvalidSample,
}

impl Fault {
    /// Whether the guard keeps the motor driver on while this fault is latched, to damp the
    /// motion (a joint-range fault: the sensors and the driver still work). Every other
    /// fault switches both actuators off.
    pub fn damps(&self) -> bool {
        matches!(self, Fault::JointRange)
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::SensorTimeout => write!(f, "no valid sensor data within sensor_timeout"),
            Fault::EStop => write!(f, "e-stop pressed"),
            Fault::Board(bits) => write!(f, "board fault (bits 0x{bits:08x})"),
            Fault::BoardRebooted => write!(f, "the board rebooted"),
            Fault::OverVelocity => write!(f, "joint velocity over velocity_limit"),
            Fault::Link => write!(f, "plant link error"),
            Fault::InvalidSample => write!(f, "a sensor sample with a joint angle that is not finite"),
            Fault::JointRange => write!(
                f,
                "the joint went past its range (safety.angle_min .. angle_max) by range_fault_margin"
            ),
        }
    }
}

/// What the guard is doing with the actuators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Not activated: outputs safe, nothing applied.
    Inactive,
    /// Applying fresh commands (possibly limited, see [`Limited`]).
    Running,
    /// A latched fault: outputs safe until cleared.
    Latched(Fault),
    /// Activated, and no command has come since: outputs safe until the controllers' first
    /// commands.
    Awaiting,
    /// Activated, but commands are missing or stale (`pressure`, `motor`: which); with
    /// `safe_together` one stale actuator makes both safe (`both_safe`).
    Stale {
        pressure: bool,
        motor: bool,
        both_safe: bool,
    },
}

impl Mode {
    /// Its name in the bridge's diagnostics (key `mode`): `inactive`, `awaiting`,
    /// `running`, `stale` or `latched`.
    pub fn name(&self) -> &'static str {
        match self {
            Mode::Inactive => "inactive",
            Mode::Awaiting => "awaiting",
            Mode::Running => "running",
            Mode::Stale { .. } => "stale",
            Mode::Latched(_) => "latched",
        }
    }

    /// Whether the bridge applies the controllers' commands (or waits for the first ones).
    pub fn applies_commands(&self) -> bool {
        matches!(self, Mode::Awaiting | Mode::Running | Mode::Stale { .. })
    }
}

/// Which limits acted on this step's commands (bit set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Limited(pub u16);

impl Limited {
    pub const PRESSURE_CLAMPED: u16 = 1 << 0;
    pub const MOTOR_CLAMPED: u16 = 1 << 1;
    pub const PRESSURE_RATE: u16 = 1 << 2;
    pub const MOTOR_RATE: u16 = 1 << 3;
    pub const BELOW_ANGLE_MIN: u16 = 1 << 4;
    pub const ABOVE_ANGLE_MAX: u16 = 1 << 5;
    pub const LIMIT_SWITCH: u16 = 1 << 6;
    /// Braking: the motor's command replaced to stop the joint before an end of its range.
    pub const BRAKING: u16 = 1 << 7;

    pub fn has(self, bit: u16) -> bool {
        self.0 & bit != 0
    }
    pub fn set(&mut self, bit: u16) {
        self.0 |= bit;
    }
    pub fn any(self) -> bool {
        self.0 != 0
    }
}

impl fmt::Display for Limited {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const NAMES: [(u16, &str); 8] = [
            (Limited::PRESSURE_CLAMPED, "pressure clamped to its limit"),
            (Limited::MOTOR_CLAMPED, "motor torque clamped to its limit"),
            (Limited::PRESSURE_RATE, "pressure rate limited"),
            (Limited::MOTOR_RATE, "motor torque rate limited"),
            (
                Limited::BELOW_ANGLE_MIN,
                "below angle_min: PAM vented, motor may only push up",
            ),
            (
                Limited::ABOVE_ANGLE_MAX,
                "above angle_max: PAM vented, motor may only push down",
            ),
            (Limited::LIMIT_SWITCH, "limit switch: PAM vented"),
            (Limited::BRAKING, "braking to stop inside the joint's range"),
        ];
        let mut first = true;
        for (bit, name) in NAMES {
            if self.has(bit) {
                if !first {
                    write!(f, "; ")?;
                }
                write!(f, "{name}")?;
                first = false;
            }
        }
        Ok(())
    }
}

/// Severity, as diagnostic_msgs levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    Ok = 0,
    Warn = 1,
    Error = 2,
}

/// The guard's state of one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GuardStatus {
    pub mode: Mode,
    pub limited: Limited,
    /// Pressure commands refused (not finite or outside the hardware range) since the last
    /// step.
    pub refused_pressure: bool,
    /// Motor commands refused likewise.
    pub refused_motor: bool,
}

impl GuardStatus {
    pub fn level(&self) -> Level {
        match self.mode {
            Mode::Latched(_) => Level::Error,
            Mode::Stale { .. } => Level::Warn,
            _ if self.limited.any() || self.refused_pressure || self.refused_motor => Level::Warn,
            _ => Level::Ok,
        }
    }
}

impl fmt::Display for GuardStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.mode {
            Mode::Inactive => write!(f, "inactive: outputs safe until activated")?,
            Mode::Running => write!(f, "running")?,
            Mode::Awaiting => write!(
                f,
                "active: waiting for the controllers' first commands; PAM vented, motor off"
            )?,
            Mode::Latched(fault) if fault.damps() => write!(
                f,
                "fault latched: {fault}; PAM vented, the motor damping the motion until clear_fault"
            )?,
            Mode::Latched(fault) => write!(
                f,
                "fault latched: {fault}; PAM vented, motor off until clear_fault"
            )?,
            Mode::Stale {
                pressure: true,
                motor: true,
                ..
            } => write!(f, "no fresh commands: PAM vented, motor off")?,
            Mode::Stale {
                pressure: true,
                both_safe,
                ..
            } => write!(
                f,
                "pressure commands stale: PAM vented{}",
                if both_safe { ", motor off" } else { "" }
            )?,
            Mode::Stale {
                motor: true,
                both_safe,
                ..
            } => write!(
                f,
                "motor commands stale: {}motor off",
                if both_safe { "PAM vented, " } else { "" }
            )?,
            Mode::Stale { .. } => write!(f, "stale")?,
        }
        if self.limited.any() {
            write!(f, "; {}", self.limited)?;
        }
        if self.refused_pressure {
            write!(
                f,
                "; rejected pressure commands (outside the regulator range or not finite)"
            )?;
        }
        if self.refused_motor {
            write!(
                f,
                "; rejected motor commands (over the motor limit or not finite)"
            )?;
        }
        Ok(())
    }
}
