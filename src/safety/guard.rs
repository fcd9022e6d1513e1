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
//! 4. braking: moving toward an end of the joint's range (`angle_min`, `angle_max`) fast
//!    enough that `brake_torque` (against gravity there) only just stops it in time, the
//!    motor's command is replaced by that brake (and the PAM vents toward `angle_max`);
//! 5. the joint-angle rule: beyond `angle_min`/`angle_max` (or a limit switch) the PAM vents
//!    and the motor may only push the arm back inside;
//! 6. rate limits against the last applied command (the safe value is never rate limited).
//!
//! Faults (e-stop, board fault bits, a reboot, over-velocity, a sample with a non-finite
//! angle, no sensor data for `sensor_timeout`, a link error, the joint past its range by
//! `range_fault_margin`) latch:
//! they deactivate the guard, and only [`Guard::clear_fault`] removes them, and only once
//! the cause is gone. A latched fault makes both actuators safe (PAM vented, driver off),
//! except a range fault: the sensors and the driver still work, so the motor damps the
//! motion (within `brake_torque`, never pushing the joint further out) rather than let the
//! arm fall.

use super::config::SafetyConfig;
use super::status::{Fault, GuardStatus, Limited, Mode};
use crate::plant::Command;

/// The damping a latched range fault applies [N m s/rad]: a falling arm (m g l = 16.5 N m)
/// comes down at under 1 rad/s.
const DAMPING: f64 = 20.0;

/// Points along the way to an end of the range at which gravity's push is taken.
const GRAVITY_POINTS: usize = 4;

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
    /// The arm's inertia [kg m^2] and gravity torque `m g l` [N m] (restoring), for the
    /// braking distance near an end of the range.
    pub inertia: f64,
    pub mgl: f64,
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

    /// Latches `fault` and deactivates. The first fault is kept, except that one which
    /// switches the actuators off replaces one that damps (an e-stop, a board fault or lost
    /// samples while a range fault damps: nothing may drive the motor then).
    pub fn latch(&mut self, fault: Fault) {
        let replaces = self.fault.is_none_or(|f| f.damps() && !fault.damps());
        if replaces {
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
        if !s.theta_dot.is_finite() {
            return Err(format!(
                "the joint velocity still reads {}: no valid velocity",
                s.theta_dot
            ));
        }
        if s.theta_dot.abs() > self.safety.velocity_limit {
            return Err(format!(
                "the joint still moves at {:.3} rad/s, over velocity_limit {}",
                s.theta_dot, self.safety.velocity_limit
            ));
        }
        let sc = &self.safety;
        let (lo, hi) = (
            sc.angle_min - sc.range_fault_margin,
            sc.angle_max + sc.range_fault_margin,
        );
        if !(lo..=hi).contains(&s.theta) {
            return Err(format!(
                "the joint is at {:.3} rad, past its range [{lo:.3}, {hi:.3}] (safety.angle_min, \
                 angle_max and range_fault_margin): bring it back inside first",
                s.theta
            ));
        }
        Ok(())
    }

    /// A valid sensor sample at the caller's monotonic time `now`. Latches the e-stop and
    /// over-velocity always; board faults, a reboot and the joint past its range (by
    /// `range_fault_margin`) while active.
    pub fn sensor(&mut self, now: f64, s: &SensorSnapshot) {
        self.sample = Some(*s);
        self.last_alive = Some(now);
        let sc = &self.safety;
        let out_of_range = s.theta > sc.angle_max + sc.range_fault_margin
            || s.theta < sc.angle_min - sc.range_fault_margin;
        // Driving the motor: applying commands, or damping a range fault.
        let driving = self.active || self.fault.is_some_and(|f| f.damps());
        if s.estop {
            self.latch(Fault::EStop);
        } else if !s.theta.is_finite() {
            self.latch(Fault::InvalidSample);
        } else if !s.theta_dot.is_finite() || s.theta_dot.abs() > self.safety.velocity_limit {
            self.latch(Fault::OverVelocity);
        } else if driving && s.rebooted {
            self.latch(Fault::BoardRebooted);
        } else if driving && s.board_faults != 0 {
            self.latch(Fault::Board(s.board_faults));
        } else if self.active && out_of_range {
            self.latch(Fault::JointRange);
        }
    }

    /// Latches [`Fault::SensorTimeout`] when active and no valid sample came for
    /// `sensor_timeout`; returns whether it latched now.
    pub fn check_timeout(&mut self, now: f64) -> bool {
        let late = self
            .last_alive
            .is_some_and(|at| now - at > self.safety.sensor_timeout);
        let driving = self.active || self.fault.is_some_and(|f| f.damps());
        if driving && late {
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
            (Some(f), _) if f.damps() => self.damp(GuardStatus {
                mode: Mode::Latched(f),
                ..status
            }),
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

    /// The output while a fault that damps is latched: the PAM vented and the motor
    /// damping the motion, within `brake_torque`, never pushing the joint further out of its
    /// range.
    fn damp(&self, mut status: GuardStatus) -> Decision {
        let s = self.sample.unwrap_or_default();
        let sc = &self.safety;
        let limit = sc
            .brake_torque
            .min(sc.motor_torque_limit)
            .min(self.arb.motor_range);
        let (high, low) = (
            s.theta > sc.angle_max || s.limit_high,
            s.theta < sc.angle_min || s.limit_low,
        );
        let target = away_from_the_end((-DAMPING * s.theta_dot).clamp(-limit, limit), high, low);
        let (torque, limited) = slew(
            target,
            self.applied.motor_torque,
            sc.motor_rate_limit * self.arb.period,
        );
        if limited {
            status.limited.set(Limited::MOTOR_RATE);
        }
        Decision {
            command: Command {
                pressure: Command::SAFE.pressure,
                motor_torque: if torque.is_finite() { torque } else { 0.0 },
            },
            valve: false,
            driver: true,
            status,
        }
    }

    /// Whether the joint, moving at `theta_dot` from `theta`, must brake now to stop before
    /// the end of its range it moves toward: the distance it needs at the deceleration the
    /// brake torque gives against gravity there, `v^2 / 2a`, reaches the distance left.
    fn must_brake(&self, theta: f64, theta_dot: f64) -> bool {
        let sc = &self.safety;
        let edge = if theta_dot > 0.0 {
            sc.angle_max
        } else if theta_dot < 0.0 {
            sc.angle_min
        } else {
            return false;
        };
        let left = (edge - theta) * theta_dot.signum();
        if left <= 0.0 {
            return true; // past the end and still moving out: stop it
        }
        // The most gravity pushes toward the end on the way there (restoring: -m g l sin
        // theta pushes to +theta), from a few points along it.
        let gravity_out = (0..=GRAVITY_POINTS)
            .map(|i| theta + (edge - theta) * i as f64 / GRAVITY_POINTS as f64)
            .map(|a| -self.arb.mgl * a.sin() * theta_dot.signum())
            .fold(0.0, f64::max);
        let brake = sc
            .brake_torque
            .min(sc.motor_torque_limit)
            .min(self.arb.motor_range);
        let decel = (brake - gravity_out) / self.arb.inertia.max(1e-9);
        // A brake weaker than gravity there cannot stop the joint: brake anyway. One period
        // of travel is added: the brake acts from the next sample.
        decel <= 0.0
            || theta_dot * theta_dot / (2.0 * decel) + theta_dot.abs() * self.arb.period >= left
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
        if torque.is_some() && self.must_brake(s.theta, s.theta_dot) {
            lim.set(Limited::BRAKING);
            // A command that already brakes harder is kept.
            let brake = sc.brake_torque.min(m_hi);
            torque = torque.map(|t| {
                if s.theta_dot > 0.0 {
                    t.min(-brake)
                } else {
                    t.max(brake)
                }
            });
            // The PAM pulls toward larger angles: it helps stop a fall toward angle_min, and
            // vents toward angle_max.
            if s.theta_dot > 0.0 && pressure.is_some() {
                pressure = Some(0.0);
            }
        }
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
            torque = torque.map(|t| away_from_the_end(t, high, low));
        }
        let period = self.arb.period;
        let step = |target: f64, from: f64, rate: f64, bit: u16, lim: &mut Limited| {
            let (v, limited) = slew(target, from, rate * period);
            if limited {
                lim.set(bit);
            }
            v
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
            let t = step(
                v,
                self.applied.motor_torque,
                sc.motor_rate_limit,
                Limited::MOTOR_RATE,
                lim,
            );
            // A ramp down from a torque toward an end stops at zero (dropping to zero is
            // never rate limited).
            away_from_the_end(t, high, low)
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

/// `target` reached from `from` by at most `step` (0: no limit), and whether that limited it.
/// A value falls toward zero at once (cutting an output is never slowed): it rises from
/// `from`, or from zero where it changes sign.
fn slew(target: f64, from: f64, step: f64) -> (f64, bool) {
    let base = if target * from > 0.0 { from } else { 0.0 };
    if step <= 0.0 || target.abs() <= base.abs() || (target - base).abs() <= step {
        (target, false)
    } else {
        (base + (target - base).clamp(-step, step), true)
    }
}

/// `torque`, never toward an end of the range the joint is at (`high`: above `angle_max` or
/// on its switch; `low` likewise); at both at once (a switch or its wiring broken), none.
fn away_from_the_end(torque: f64, high: bool, low: bool) -> f64 {
    match (high, low) {
        (true, true) => 0.0,
        (true, false) => torque.min(0.0),
        (false, true) => torque.max(0.0),
        (false, false) => torque,
    }
}
