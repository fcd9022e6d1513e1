//! [`Guard`]: what the plant bridge lets through to the actuators. It takes the commands the
//! controllers offer, each stamped with the sample time it answers, and the sensor samples,
//! and decides once per sample: the command to apply and the enables of valve and driver.
//!
//! Order of the rules in [`Guard::decide`]:
//! 1. not activated, or a latched fault: safe outputs (PAM vented, motor off, both disabled);
//! 2. freshness: until the first command after activation, both actuators are safe
//!    (awaiting); then a command answering a sample more than `command_timeout_periods - 1`
//!    periods old (or a future one) is stale and that actuator is safe; with
//!    `safe_together`, both are;
//! 3. limits: pressure into [0, `pressure_max`], torque into +-`motor_torque_limit`;
//! 4. the joint-angle rule: beyond `angle_min`/`angle_max` (or a limit switch) the PAM vents
//!    and the motor may only push the arm back inside;
//! 5. rate limits against the last applied command (the safe value is never rate limited).
//!
//! Faults (e-stop, board fault bits, a reboot, over-velocity, no sensor data for
//! `sensor_timeout`, a link error) latch: they deactivate the guard, and only
//! [`Guard::clear_fault`] removes them, and only once the cause is gone.

use super::config::SafetyConfig;
use super::status::{Fault, GuardStatus, Limited, Mode};
use crate::plant::Command;

/// A command one controller offers, with the time of the sample it answers [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offer {
    pub value: f64,
    pub answers: f64,
}

/// A command refused outright (never applied, not even clamped).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("{what} command {value} is not finite")]
    NotFinite { what: &'static str, value: f64 },
    #[error("{what} command {value} is outside the hardware range [{lo}, {hi}]")]
    OutOfRange {
        what: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    },
}

/// One sensor sample, as the guard needs it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorSnapshot {
    /// The sample's plant (board) time [s]; commands answer this.
    pub time: f64,
    pub theta: f64,
    pub theta_dot: f64,
    pub estop: bool,
    pub limit_low: bool,
    pub limit_high: bool,
    /// The board's fault bits (0: none).
    pub board_faults: u32,
    /// The first sample after the board restarted.
    pub rebooted: bool,
}

/// How the bridge arbitrates and what the hardware can take at all (beyond it a command is
/// refused, not clamped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arbitration {
    /// The control period [s].
    pub period: f64,
    /// Commands older than this many periods are stale.
    pub command_timeout_periods: u32,
    /// One stale actuator makes both safe.
    pub safe_together: bool,
    /// The regulator's range [MPa].
    pub pressure_range: (f64, f64),
    /// The motor's hardware limit [N m].
    pub motor_range: f64,
}

/// The outputs of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub command: Command,
    /// The regulator may be driven (else it vents).
    pub valve: bool,
    /// The motor driver may be enabled.
    pub driver: bool,
    pub status: GuardStatus,
}

/// Counters for the bridge's statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Counters {
    pub refused: u64,
    pub limited_steps: u64,
    pub faults_latched: u64,
}

/// The safety state machine.
#[derive(Debug, Clone)]
pub struct Guard {
    safety: SafetyConfig,
    arb: Arbitration,
    pressure: Option<Offer>,
    motor: Option<Offer>,
    applied: Command,
    active: bool,
    fault: Option<Fault>,
    sample: Option<SensorSnapshot>,
    /// The caller's monotonic time of the latest valid sample, or of activation.
    last_alive: Option<f64>,
    refused_pressure: bool,
    refused_motor: bool,
    pub counters: Counters,
}

impl Guard {
    /// A guard that starts inactive.
    pub fn new(safety: SafetyConfig, arb: Arbitration) -> Self {
        Self {
            safety,
            arb,
            pressure: None,
            motor: None,
            applied: Command::SAFE,
            active: false,
            fault: None,
            sample: None,
            last_alive: None,
            refused_pressure: false,
            refused_motor: false,
            counters: Counters::default(),
        }
    }

    /// New limits, from the next decision on.
    pub fn set_config(&mut self, safety: SafetyConfig, arb: Arbitration) {
        self.safety = safety;
        self.arb = arb;
    }

    pub fn safety(&self) -> &SafetyConfig {
        &self.safety
    }

    pub fn is_active(&self) -> bool {
        self.active
    }

    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }

    /// Starts applying commands. Refused while a fault is latched, while the latest sample
    /// shows the e-stop or board faults, or with no sensor sample within `sensor_timeout`.
    pub fn activate(&mut self, now: f64) -> Result<(), String> {
        self.can_activate(now)?;
        self.active = true;
        // Old offers are not applied: only commands answering samples from now on.
        self.pressure = None;
        self.motor = None;
        self.last_alive = Some(now);
        Ok(())
    }

    /// Whether [`Guard::activate`] would succeed now, and why not.
    pub fn can_activate(&self, now: f64) -> Result<(), String> {
        if let Some(f) = self.fault {
            return Err(format!("a fault is latched ({f}): call clear_fault first"));
        }
        self.cause_present(now)
    }

    /// Stops applying commands: outputs safe.
    pub fn deactivate(&mut self) {
        self.active = false;
    }

    /// Latches `fault` (the first one is kept) and deactivates.
    pub fn latch(&mut self, fault: Fault) {
        if self.fault.is_none() {
            self.fault = Some(fault);
            self.counters.faults_latched += 1;
        }
        self.active = false;
    }

    /// Clears a latched fault once its cause is gone. The guard stays inactive.
    pub fn clear_fault(&mut self, now: f64) -> Result<(), String> {
        self.cause_present(now)?;
        self.fault = None;
        Ok(())
    }

    fn cause_present(&self, now: f64) -> Result<(), String> {
        let Some(s) = self.sample else {
            return Err("no sensor data yet".into());
        };
        if let Some(at) = self.last_alive {
            if now - at > self.safety.sensor_timeout {
                return Err(format!(
                    "no sensor data for {:.3} s (sensor_timeout {} s)",
                    now - at,
                    self.safety.sensor_timeout
                ));
            }
        }
        if s.estop {
            return Err("the e-stop is still pressed: release it first".into());
        }
        if s.board_faults != 0 {
            return Err(format!(
                "the board still reports faults (bits 0x{:08x})",
                s.board_faults
            ));
        }
        if s.theta_dot.abs() > self.safety.velocity_limit {
            return Err(format!(
                "the joint still moves at {:.3} rad/s, over velocity_limit {}",
                s.theta_dot, self.safety.velocity_limit
            ));
        }
        Ok(())
    }

    /// A valid sensor sample at the caller's monotonic time `now`. Latches the e-stop and
    /// over-velocity always; board faults and a reboot while active.
    pub fn sensor(&mut self, now: f64, s: &SensorSnapshot) {
        self.sample = Some(*s);
        self.last_alive = Some(now);
        if s.estop {
            self.latch(Fault::EStop);
        } else if !s.theta_dot.is_finite() || s.theta_dot.abs() > self.safety.velocity_limit {
            self.latch(Fault::OverVelocity);
        } else if self.active && s.rebooted {
            self.latch(Fault::BoardRebooted);
        } else if self.active && s.board_faults != 0 {
            self.latch(Fault::Board(s.board_faults));
        }
    }

    /// Latches [`Fault::SensorTimeout`] when active and no valid sample came for
    /// `sensor_timeout`; returns whether it latched now.
    pub fn check_timeout(&mut self, now: f64) -> bool {
        let late = self
            .last_alive
            .is_some_and(|at| now - at > self.safety.sensor_timeout);
        if self.active && late {
            self.latch(Fault::SensorTimeout);
            return true;
        }
        false
    }

    fn check(
        what: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
        refused: &mut bool,
        counters: &mut Counters,
    ) -> Result<(), Refusal> {
        let r = if !value.is_finite() {
            Err(Refusal::NotFinite { what, value })
        } else if value < lo - 1e-9 || value > hi + 1e-9 {
            Err(Refusal::OutOfRange {
                what,
                value,
                lo,
                hi,
            })
        } else {
            return Ok(());
        };
        *refused = true;
        counters.refused += 1;
        r
    }

    /// A pressure command [MPa] answering the sample at `answers` [s].
    pub fn offer_pressure(&mut self, value: f64, answers: f64) -> Result<(), Refusal> {
        let (lo, hi) = self.arb.pressure_range;
        Self::check(
            "pressure",
            value,
            lo,
            hi,
            &mut self.refused_pressure,
            &mut self.counters,
        )?;
        self.pressure = Some(Offer { value, answers });
        Ok(())
    }

    /// A motor torque command [N m] answering the sample at `answers` [s].
    pub fn offer_motor(&mut self, value: f64, answers: f64) -> Result<(), Refusal> {
        let hi = self.arb.motor_range;
        Self::check(
            "motor",
            value,
            -hi,
            hi,
            &mut self.refused_motor,
            &mut self.counters,
        )?;
        self.motor = Some(Offer { value, answers });
        Ok(())
    }

    fn fresh(&self, offer: Option<Offer>) -> Option<f64> {
        let s = self.sample?;
        let o = offer?;
        let age = (s.time - o.answers) / self.arb.period;
        let max = self.arb.command_timeout_periods as f64 - 0.5;
        (age > -0.5 && age < max).then_some(o.value)
    }

    /// Both commands answer the latest sample exactly (lockstep: the step may advance).
    pub fn answered(&self) -> bool {
        let Some(s) = self.sample else { return false };
        let this = |o: Option<Offer>| {
            o.is_some_and(|o| ((s.time - o.answers) / self.arb.period).abs() < 0.5)
        };
        this(self.pressure) && this(self.motor)
    }

    /// The outputs for the latest sample.
    pub fn decide(&mut self) -> Decision {
        let mut status = GuardStatus {
            mode: Mode::Running,
            limited: Limited::default(),
            refused_pressure: std::mem::take(&mut self.refused_pressure),
            refused_motor: std::mem::take(&mut self.refused_motor),
        };
        let safe = |mode, status: GuardStatus| Decision {
            command: Command::SAFE,
            valve: false,
            driver: false,
            status: GuardStatus { mode, ..status },
        };
        let d = match (self.fault, self.active) {
            (Some(f), _) => safe(Mode::Latched(f), status),
            (None, false) => safe(Mode::Inactive, status),
            (None, true) => self.limit(&mut status),
        };
        if d.status.limited.any() {
            self.counters.limited_steps += 1;
        }
        self.applied = d.command;
        d
    }

    fn limit(&self, status: &mut GuardStatus) -> Decision {
        let s = self.sample.unwrap_or_default();
        let (mut p, mut m) = (self.fresh(self.pressure), self.fresh(self.motor));
        if self.pressure.is_none() && self.motor.is_none() {
            status.mode = Mode::Awaiting;
        } else if p.is_none() || m.is_none() {
            status.mode = Mode::Stale {
                pressure: p.is_none(),
                motor: m.is_none(),
                both_safe: self.arb.safe_together,
            };
            if self.arb.safe_together {
                (p, m) = (None, None);
            }
        }
        let lim = &mut status.limited;
        let sc = &self.safety;
        let p_hi = sc.pressure_max.min(self.arb.pressure_range.1);
        let m_hi = sc.motor_torque_limit.min(self.arb.motor_range);
        let mut pressure = p.map(|v| {
            if v > p_hi {
                lim.set(Limited::PRESSURE_CLAMPED);
            }
            v.clamp(0.0, p_hi)
        });
        let mut torque = m.map(|v| {
            if v.abs() > m_hi {
                lim.set(Limited::MOTOR_CLAMPED);
            }
            v.clamp(-m_hi, m_hi)
        });
        let high = s.theta > sc.angle_max || s.limit_high;
        let low = s.theta < sc.angle_min || s.limit_low;
        if high || low {
            lim.set(if s.limit_high || s.limit_low {
                Limited::LIMIT_SWITCH
            } else if high {
                Limited::ABOVE_ANGLE_MAX
            } else {
                Limited::BELOW_ANGLE_MIN
            });
            if pressure.is_some() {
                pressure = Some(0.0);
            }
            torque = torque.map(|t| if high { t.min(0.0) } else { t.max(0.0) });
        }
        let step = |target: f64, from: f64, rate: f64, bit: u16, lim: &mut Limited| {
            let d = rate * self.arb.period;
            if rate > 0.0 && target != 0.0 && (target - from).abs() > d {
                lim.set(bit);
                from + (target - from).clamp(-d, d)
            } else {
                target
            }
        };
        let pressure = pressure.map(|v| {
            step(
                v,
                self.applied.pressure,
                sc.pressure_rate_limit,
                Limited::PRESSURE_RATE,
                lim,
            )
        });
        let torque = torque.map(|v| {
            step(
                v,
                self.applied.motor_torque,
                sc.motor_rate_limit,
                Limited::MOTOR_RATE,
                lim,
            )
        });
        Decision {
            command: Command {
                pressure: pressure.unwrap_or(Command::SAFE.pressure),
                motor_torque: torque.unwrap_or(Command::SAFE.motor_torque),
            },
            valve: pressure.is_some(),
            driver: torque.is_some(),
            status: *status,
        }
    }
}
