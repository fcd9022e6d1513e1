//! The board's logic without sockets: the simulated arm behind the I/O board's converters,
//! its watchdog, e-stop and reboot latches, and its command acceptance rules
//! (docs/hardware-protocol.md, "Board behaviour").
//!
//! Time is the board's own: [`Board::step`] advances it by one period, [`Board::receive`]
//! is told the board time a datagram arrived at. Nothing here reads a clock or a socket.

use pe_hybrid::hardware::{
    enable, faults, inputs, status, Calibration, CommandPacket, DecodeError, SensorPacket,
};
use pe_hybrid::model::params::{check_non_negative, check_positive, check_range};
use pe_hybrid::model::{ModelParams, ParamError};
use pe_hybrid::plant::noise::Gaussian;
use pe_hybrid::plant::{Command, Plant, SimConfig, SimPlant};
use serde::Serialize;
use std::collections::VecDeque;

/// The most commands held in flight (a flooding host cannot grow memory without bound).
const MAX_IN_FLIGHT: usize = 4096;

/// The board's settings (the emulator's flags of the same names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardConfig {
    /// Sensor packet rate [Hz]. Default 250.
    pub rate_hz: f64,
    /// No valid command for this long trips the watchdog [ms]. Default 40 (10 periods at
    /// 250 Hz): a link losing 10 % of its datagrams each way does not trip it in a minute,
    /// where 12 ms trips 14 times a minute at 5 % (`launch_scripts/watchdog_loss.sh`); a dead
    /// link trips it within 44 ms (checked at each period's start).
    pub watchdog_ms: f64,
    /// A command answering a sensor packet more than this many packets older than the
    /// newest one is stale. Default 3.
    pub max_command_age: u32,
    /// Time from a command's arrival to its taking effect [ms]. Default 0.
    pub delay_ms: f64,
    /// A/D noise standard deviation [counts] on the load cell and both pressure sensors.
    pub adc_noise: f64,
    /// Seed of the A/D noise.
    pub seed: u64,
    /// Supply pressure [MPa] the supply sensor reads.
    pub supply_mpa: f64,
    /// The lower limit switch is made at or below this angle [rad].
    pub limit_low: f64,
    /// The upper limit switch is made at or above this angle [rad].
    pub limit_high: f64,
}

impl Default for BoardConfig {
    fn default() -> Self {
        Self {
            rate_hz: 250.0,
            watchdog_ms: 40.0,
            max_command_age: 3,
            delay_ms: 0.0,
            adc_noise: 0.0,
            seed: 1,
            supply_mpa: 0.7,
            limit_low: -3.5,
            limit_high: 6.6,
        }
    }
}

impl BoardConfig {
    /// Checks every value; the key is the flag's name without its dashes.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("rate", self.rate_hz, 1.0, 10_000.0, "in [1, 10000] Hz")?;
        check_positive("watchdog-ms", self.watchdog_ms)?;
        let period_ms = 1e3 / self.rate_hz;
        if self.watchdog_ms < period_ms {
            return Err(ParamError::Inconsistent {
                key: "watchdog-ms".into(),
                reason: format!(
                    "{} ms is shorter than one period ({period_ms} ms at {} Hz)",
                    self.watchdog_ms, self.rate_hz
                ),
            });
        }
        check_range("delay-ms", self.delay_ms, 0.0, 1000.0, "in [0, 1000] ms")?;
        check_range("adc-noise", self.adc_noise, 0.0, 1e4, "in [0, 1e4] counts")?;
        check_non_negative("supply-pressure", self.supply_mpa)?;
        check_range(
            "limit-low",
            self.limit_low,
            -1e3,
            1e3,
            "in [-1000, 1000] rad",
        )?;
        check_range(
            "limit-high",
            self.limit_high,
            -1e3,
            1e3,
            "in [-1000, 1000] rad",
        )?;
        if self.limit_high <= self.limit_low {
            return Err(ParamError::Inconsistent {
                key: "limit-low, limit-high".into(),
                reason: format!(
                    "limit-low {} must be below limit-high {}",
                    self.limit_low, self.limit_high
                ),
            });
        }
        Ok(())
    }

    fn period_us(&self) -> u64 {
        (1e6 / self.rate_hz).round() as u64
    }
}

/// Why the board ignored a command datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Rejection {
    /// Not a valid command packet (length, magic, version, kind, CRC).
    #[error("{0}")]
    Decode(#[from] DecodeError),
    /// The same command sequence as the last accepted one.
    #[error("duplicate command {sequence}")]
    Duplicate { sequence: u32 },
    /// A command sequence older than the last accepted one.
    #[error("command {sequence} is older than the last accepted {last}")]
    OutOfOrder { sequence: u32, last: u32 },
    /// It answers a sensor packet too old (or not yet sent).
    #[error(
        "stale command: answers sensor packet {answers}, newest is {}, at most {max_age} apart allowed",
        newest.map_or("none".to_string(), |n| n.to_string())
    )]
    Stale {
        answers: u32,
        newest: Option<u32>,
        max_age: u32,
    },
}

impl Rejection {
    /// The datagram was a well-formed command packet (so its sender is a peer), only not
    /// one to act on.
    pub fn is_well_formed(&self) -> bool {
        !matches!(self, Rejection::Decode(_))
    }
}

/// What the board's outputs are driving now.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Outputs {
    /// The regulator D/A code on the output (the 0 MPa code when vented).
    pub regulator_dac: u16,
    /// The motor D/A code on the output (the zero-current code when disabled).
    pub motor_dac: u16,
    /// The enables in force ([`enable`] bits; 0 while a latch holds the outputs safe).
    pub enable: u8,
    /// Regulator set pressure after the D/A [MPa] (0 when vented).
    pub pressure: f64,
    /// Motor torque at the joint after the D/A [N m] (0 when disabled).
    pub torque: f64,
    /// The sensor sequence the command in force answered.
    pub answers: Option<u32>,
    /// How many sensor packets newer than `answers` the board had sent when it accepted
    /// that command.
    pub answers_age: Option<u32>,
    /// The host's sequence of the command in force.
    pub command_sequence: Option<u32>,
}

/// The board's event counters (since the emulator started; a reboot does not clear them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct BoardCounters {
    /// Datagrams handed to `receive`.
    pub received: u64,
    pub accepted: u64,
    pub rejected_length: u64,
    pub rejected_magic: u64,
    pub rejected_version: u64,
    pub rejected_kind: u64,
    pub rejected_crc: u64,
    pub stale: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    pub watchdog_trips: u64,
    pub estop_presses: u64,
    /// Latches cleared by a command with enables off.
    pub rearms: u64,
    pub reboots: u64,
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    apply_at_us: u64,
    command: CommandPacket,
    age: u32,
}

/// The emulated I/O board with the simulated arm behind it.
#[derive(Debug, Clone)]
pub struct Board {
    plant: SimPlant,
    cal: Calibration,
    cfg: BoardConfig,
    period_us: u64,
    watchdog_us: u64,
    delay_us: u64,
    noise: Gaussian,
    /// Board time [us] since the last boot.
    board_time_us: u64,
    /// Time since the emulator started [us] (the simulation's clock).
    run_time_us: u64,
    next_sequence: u32,
    newest: Option<u32>,
    last_valid_us: Option<u64>,
    last_command_seq: Option<u32>,
    last_answers: Option<u32>,
    in_flight: VecDeque<InFlight>,
    in_effect: Option<(CommandPacket, u32)>,
    outputs: Outputs,
    booted: bool,
    watchdog_latched: bool,
    estop_latched: bool,
    estop_pressed: bool,
    bad_command: bool,
    counters: BoardCounters,
}

impl Board {
    /// A freshly booted board (outputs safe, watchdog latched) with the arm at the sim's
    /// initial state. `model`, `calibration` and `config` are assumed validated.
    pub fn new(
        model: &ModelParams,
        sim: &SimConfig,
        calibration: &Calibration,
        config: &BoardConfig,
    ) -> Self {
        let period_us = config.period_us().max(1);
        let mut board = Self {
            plant: SimPlant::new(model, sim),
            cal: *calibration,
            cfg: *config,
            period_us,
            watchdog_us: (config.watchdog_ms * 1e3).round() as u64,
            delay_us: (config.delay_ms * 1e3).round() as u64,
            noise: Gaussian::new(config.seed),
            board_time_us: 0,
            run_time_us: 0,
            next_sequence: 0,
            newest: None,
            last_valid_us: None,
            last_command_seq: None,
            last_answers: None,
            in_flight: VecDeque::with_capacity(64),
            in_effect: None,
            outputs: Outputs {
                regulator_dac: 0,
                motor_dac: 0,
                enable: 0,
                pressure: 0.0,
                torque: 0.0,
                answers: None,
                answers_age: None,
                command_sequence: None,
            },
            booted: true,
            watchdog_latched: true,
            estop_latched: false,
            estop_pressed: false,
            bad_command: false,
            counters: BoardCounters::default(),
        };
        board.refresh_outputs();
        board
    }

    /// The sensor packet for the current instant (encoder quantized to counts, A/D
    /// readings quantized with noise); increments the sequence.
    pub fn sensor_packet(&mut self) -> SensorPacket {
        // The load cell sits in the wire: it reads the tension that acts at the pulley.
        let force = self.plant.wire_force();
        let (_, _, pressure) = self.plant.true_state();
        let theta = self.theta();
        let std = self.cfg.adc_noise;
        let mut noise = || {
            if std > 0.0 {
                std * self.noise.sample()
            } else {
                0.0
            }
        };
        let c = &self.cal;
        let (n_load, n_p, n_s) = (noise(), noise(), noise());
        let packet = SensorPacket {
            sequence: self.next_sequence,
            board_time_us: self.board_time_us,
            encoder_count: c.count_from_angle(theta),
            load_cell_adc: c.adc_from_force(force + n_load * c.load_cell.newtons_per_count),
            pressure_adc: c.adc_from_pressure(pressure + n_p * c.pressure_sensor.mpa_per_count),
            supply_pressure_adc: c.adc_from_supply_pressure(
                self.cfg.supply_mpa + n_s * c.supply_sensor.mpa_per_count,
            ),
            inputs: self.input_bits(),
            status: self.status_bits(),
            faults: self.fault_bits(),
        };
        self.bad_command = false; // reported once
        self.newest = Some(self.next_sequence);
        self.next_sequence = self.next_sequence.wrapping_add(1);
        packet
    }

    /// Takes a datagram that arrived at board time `now_us`. An accepted command feeds the
    /// watchdog and takes effect `delay_ms` later, in the period that contains that instant.
    pub fn receive(&mut self, bytes: &[u8], now_us: u64) -> Result<(), Rejection> {
        self.counters.received += 1;
        let command = match CommandPacket::decode(bytes) {
            Ok(c) => c,
            Err(e) => {
                let c = &mut self.counters;
                match e {
                    DecodeError::WrongLength { .. } => c.rejected_length += 1,
                    DecodeError::BadMagic(_) => c.rejected_magic += 1,
                    DecodeError::BadVersion { .. } => c.rejected_version += 1,
                    DecodeError::WrongKind { .. } => c.rejected_kind += 1,
                    DecodeError::BadCrc { .. } => c.rejected_crc += 1,
                }
                self.bad_command = true;
                return Err(e.into());
            }
        };
        if let Some(last) = self.last_command_seq {
            let ahead = command.sequence.wrapping_sub(last) as i32;
            if ahead == 0 {
                self.counters.duplicates += 1;
                return Err(Rejection::Duplicate {
                    sequence: command.sequence,
                });
            }
            if ahead < 0 {
                self.counters.out_of_order += 1;
                return Err(Rejection::OutOfOrder {
                    sequence: command.sequence,
                    last,
                });
            }
        }
        let max_age = self.cfg.max_command_age;
        let age = self.newest.map(|n| n.wrapping_sub(command.answers));
        let age = match age {
            Some(a) if a <= max_age => a,
            _ => {
                self.counters.stale += 1;
                self.bad_command = true;
                return Err(Rejection::Stale {
                    answers: command.answers,
                    newest: self.newest,
                    max_age,
                });
            }
        };
        self.counters.accepted += 1;
        self.last_valid_us = Some(now_us);
        self.last_command_seq = Some(command.sequence);
        self.last_answers = Some(command.answers);
        if self.in_flight.len() >= MAX_IN_FLIGHT {
            self.in_flight.pop_front();
        }
        self.in_flight.push_back(InFlight {
            apply_at_us: now_us + self.delay_us,
            command,
            age,
        });
        Ok(())
    }

    /// One period: latch a pressed e-stop, check the watchdog, then integrate the arm to
    /// the next sample instant, applying each command in flight at its effect time.
    pub fn step(&mut self) {
        let t0 = self.board_time_us;
        let t1 = t0 + self.period_us;
        if self.estop_pressed && !self.estop_latched {
            self.estop_latched = true;
            self.refresh_outputs();
        }
        if !self.watchdog_latched {
            let fresh = self
                .last_valid_us
                .is_some_and(|t| t0.saturating_sub(t) < self.watchdog_us);
            if !fresh {
                self.trip_watchdog();
            }
        }
        let mut at = t0;
        while let Some(next) = self.in_flight.front().copied() {
            if next.apply_at_us >= t1 {
                break;
            }
            self.in_flight.pop_front();
            if next.apply_at_us > at {
                self.advance(next.apply_at_us - at);
                at = next.apply_at_us;
            }
            self.apply(next.command, next.age);
        }
        if t1 > at {
            self.advance(t1 - at);
        }
        self.board_time_us = t1;
        self.run_time_us += self.period_us;
    }

    /// Presses (`true`) or releases the e-stop input. A press vents the PAM and disables the
    /// driver at once and latches; a release leaves the latch until a command with enables
    /// off is applied.
    pub fn set_estop(&mut self, pressed: bool) {
        if pressed && !self.estop_pressed {
            self.counters.estop_presses += 1;
        }
        self.estop_pressed = pressed;
        if pressed {
            self.estop_latched = true;
            self.refresh_outputs();
        }
    }

    /// A board reboot: sequence and board time restart at 0, outputs safe, commands
    /// forgotten, BOOTED and the watchdog latched. The arm goes on moving.
    pub fn reboot(&mut self) {
        self.counters.reboots += 1;
        self.board_time_us = 0;
        self.next_sequence = 0;
        self.newest = None;
        self.last_valid_us = None;
        self.last_command_seq = None;
        self.last_answers = None;
        self.in_flight.clear();
        self.in_effect = None;
        self.booted = true;
        self.watchdog_latched = true;
        self.estop_latched = self.estop_pressed;
        self.bad_command = false;
        self.refresh_outputs();
    }

    fn trip_watchdog(&mut self) {
        self.counters.watchdog_trips += 1;
        self.watchdog_latched = true;
        self.in_effect = None;
        self.in_flight.clear();
        self.last_command_seq = None;
        self.refresh_outputs();
    }

    /// A command takes effect: enables off with the e-stop released clears the latches;
    /// while a latch holds, the outputs stay safe whatever the command says.
    fn apply(&mut self, command: CommandPacket, age: u32) {
        if command.enable & (enable::VALVE | enable::DRIVER) == 0
            && !self.estop_pressed
            && (self.watchdog_latched || self.estop_latched || self.booted)
        {
            self.watchdog_latched = false;
            self.estop_latched = false;
            self.booted = false;
            self.counters.rearms += 1;
        }
        self.in_effect = Some((command, age));
        self.refresh_outputs();
    }

    fn latched(&self) -> bool {
        self.watchdog_latched || self.estop_latched || self.estop_pressed
    }

    /// Recomputes the outputs from the command in force and the latches, and drives the arm.
    fn refresh_outputs(&mut self) {
        let c = &self.cal;
        let vent_code = c.regulator_dac(0.0).code;
        let zero_code = c.motor_zero_dac();
        let in_force = if self.latched() { None } else { self.in_effect };
        let (cmd, age) = match in_force {
            Some((cmd, age)) => (Some(cmd), Some(age)),
            None => (None, None),
        };
        let en = cmd.map_or(0, |c| c.enable) & (enable::VALVE | enable::DRIVER);
        let valve = en & enable::VALVE != 0;
        let driver = en & enable::DRIVER != 0;
        let regulator_dac = match cmd {
            Some(cmd) if valve => cmd.regulator_dac,
            _ => vent_code,
        };
        let motor_dac = match cmd {
            Some(cmd) if driver => cmd.motor_dac,
            _ => zero_code,
        };
        self.outputs = Outputs {
            regulator_dac,
            motor_dac,
            enable: en,
            pressure: if valve {
                c.pressure_from_dac(regulator_dac)
            } else {
                0.0
            },
            torque: if driver {
                c.torque_from_dac(motor_dac)
            } else {
                0.0
            },
            answers: cmd.map(|c| c.answers),
            answers_age: age,
            command_sequence: cmd.map(|c| c.sequence),
        };
        let written = self.plant.write(&Command {
            pressure: self.outputs.pressure,
            motor_torque: self.outputs.torque,
        });
        // Finite by construction (a validated calibration maps codes to finite values).
        debug_assert!(written.is_ok(), "{written:?}");
    }

    fn advance(&mut self, dt_us: u64) {
        let advanced = self.plant.advance(dt_us as f64 * 1e-6);
        debug_assert!(advanced.is_ok(), "{advanced:?}");
    }

    fn theta(&self) -> f64 {
        self.plant.true_state().0
    }

    /// The digital inputs as the board reads them now.
    pub fn input_bits(&self) -> u16 {
        let theta = self.theta();
        let mut bits = 0;
        if self.estop_pressed {
            bits |= inputs::ESTOP;
        }
        if theta <= self.cfg.limit_low {
            bits |= inputs::LIMIT_LOW;
        }
        if theta >= self.cfg.limit_high {
            bits |= inputs::LIMIT_HIGH;
        }
        bits
    }

    /// The status word as the next sensor packet will carry it.
    pub fn status_bits(&self) -> u16 {
        let mut bits = status::EMULATED;
        if self.booted {
            bits |= status::BOOTED;
        }
        if self.watchdog_latched {
            bits |= status::WATCHDOG_TRIPPED;
        }
        if self.outputs.enable & enable::VALVE != 0 {
            bits |= status::VALVE_ENABLED;
        }
        if self.outputs.enable & enable::DRIVER != 0 {
            bits |= status::DRIVER_ENABLED;
        }
        if self.estop_latched {
            bits |= status::ESTOP_LATCHED;
        }
        bits
    }

    /// The fault word as the next sensor packet will carry it.
    pub fn fault_bits(&self) -> u32 {
        let mut bits = 0;
        if self.watchdog_latched {
            bits |= faults::WATCHDOG;
        }
        if self.estop_pressed || self.estop_latched {
            bits |= faults::ESTOP;
        }
        if self.bad_command {
            bits |= faults::BAD_COMMAND;
        }
        if self.input_bits() & (inputs::LIMIT_LOW | inputs::LIMIT_HIGH) != 0 {
            bits |= faults::LIMIT_SWITCH;
        }
        bits
    }

    /// Board time [us] since the last boot.
    pub fn board_time_us(&self) -> u64 {
        self.board_time_us
    }

    /// Time since the emulator started [us].
    pub fn run_time_us(&self) -> u64 {
        self.run_time_us
    }

    /// The period [us].
    pub fn period_us(&self) -> u64 {
        self.period_us
    }

    /// The sequence of the newest sensor packet built since the last boot.
    pub fn newest_sequence(&self) -> Option<u32> {
        self.newest
    }

    /// The `answers` of the last accepted command since the last boot.
    pub fn last_answers(&self) -> Option<u32> {
        self.last_answers
    }

    pub fn outputs(&self) -> &Outputs {
        &self.outputs
    }

    pub fn counters(&self) -> &BoardCounters {
        &self.counters
    }

    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    /// The arm's true `(theta, theta_dot, pressure)`.
    pub fn true_state(&self) -> (f64, f64, f64) {
        self.plant.true_state()
    }

    /// What acts on the arm now, noise-free: the wire's tension [N], the PAM torque it
    /// delivers [N m], and the motor torque in force [N m] (the plant's, after its motor
    /// limit: applied over the period that ends now).
    pub fn true_torques(&self) -> TrueTorques {
        TrueTorques {
            wire_force: self.plant.wire_force(),
            pam: self.plant.pam_torque(),
            motor: self.plant.applied().motor_torque,
        }
    }

    pub fn watchdog_latched(&self) -> bool {
        self.watchdog_latched
    }

    pub fn estop_latched(&self) -> bool {
        self.estop_latched
    }

    pub fn estop_pressed(&self) -> bool {
        self.estop_pressed
    }

    pub fn booted(&self) -> bool {
        self.booted
    }
}

/// See [`Board::true_torques`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueTorques {
    pub wire_force: f64,
    pub pam: f64,
    pub motor: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use pe_hybrid::hardware::protocol::reseal;

    /// A host that answers the newest sensor packet at its own board time (lockstep).
    struct Host {
        sequence: u32,
    }

    impl Host {
        fn command(
            &mut self,
            answers: &SensorPacket,
            enable: u8,
            p: f64,
            tau: f64,
        ) -> CommandPacket {
            let c = Calibration::default();
            self.sequence += 1;
            CommandPacket {
                sequence: self.sequence,
                board_time_us: answers.board_time_us,
                regulator_dac: c.regulator_dac(p).code,
                motor_dac: c.motor_dac(tau).code,
                enable,
                answers: answers.sequence,
            }
        }

        /// One period: read a packet, answer it, step.
        fn period(&mut self, b: &mut Board, enable: u8, p: f64, tau: f64) -> SensorPacket {
            let s = b.sensor_packet();
            let cmd = self.command(&s, enable, p, tau);
            b.receive(&cmd.encode(), b.board_time_us()).unwrap();
            b.step();
            s
        }
    }

    const BOTH: u8 = enable::VALVE | enable::DRIVER;

    fn board(cfg: BoardConfig) -> Board {
        Board::new(
            &ModelParams::default(),
            &SimConfig::default(),
            &Calibration::default(),
            &cfg,
        )
    }

    /// A board that has been re-armed and is running with both outputs enabled.
    fn running() -> (Board, Host) {
        running_with(BoardConfig::default())
    }

    /// A running board with a 12 ms (3-period) watchdog, to test the watchdog's rule.
    fn running_12ms() -> (Board, Host) {
        running_with(BoardConfig {
            watchdog_ms: 12.0,
            ..BoardConfig::default()
        })
    }

    fn running_with(config: BoardConfig) -> (Board, Host) {
        let mut b = board(config);
        let mut h = Host { sequence: 0 };
        h.period(&mut b, 0, 0.0, 0.0);
        for _ in 0..5 {
            h.period(&mut b, BOTH, 0.3, 5.0);
        }
        assert_eq!(b.outputs().enable, BOTH);
        (b, h)
    }

    #[test]
    fn boots_latched_and_rearms_with_enables_off() {
        let mut b = board(BoardConfig::default());
        let mut h = Host { sequence: 0 };
        let s = b.sensor_packet();
        assert_eq!((s.sequence, s.board_time_us), (0, 0));
        assert_ne!(s.status & status::BOOTED, 0);
        assert_ne!(s.status & status::WATCHDOG_TRIPPED, 0);
        assert_ne!(s.faults & faults::WATCHDOG, 0);
        // Enables set while latched: accepted (feeds the watchdog) but not applied.
        let cmd = h.command(&s, BOTH, 0.3, 5.0);
        b.receive(&cmd.encode(), 0).unwrap();
        b.step();
        assert_eq!(b.outputs().enable, 0);
        assert_eq!(b.outputs().pressure, 0.0);
        assert!(b.watchdog_latched());
        // Enables off: clears the latch and BOOTED; the next command applies.
        h.period(&mut b, 0, 0.0, 0.0);
        assert!(!b.watchdog_latched() && !b.booted());
        let s = h.period(&mut b, BOTH, 0.3, 5.0);
        assert_eq!(s.status & (status::BOOTED | status::WATCHDOG_TRIPPED), 0);
        assert_eq!(b.outputs().enable, BOTH);
        assert_eq!(b.counters().rearms, 1);
    }

    /// Outputs are the D/A values converted back, the encoder is quantized to counts and
    /// the A/D readings to codes.
    #[test]
    fn quantization() {
        let (mut b, _) = running();
        let c = Calibration::default();
        let o = *b.outputs();
        assert_eq!(o.pressure, c.pressure_from_dac(c.regulator_dac(0.3).code));
        assert_eq!(o.torque, c.torque_from_dac(c.motor_dac(5.0).code));
        assert!((o.pressure - 0.3).abs() <= c.regulator_lsb());
        let (theta, _, p) = b.true_state();
        let s = b.sensor_packet();
        assert_eq!(s.encoder_count, c.count_from_angle(theta));
        assert!((c.angle(s.encoder_count) - theta).abs() <= 0.5 * c.angle_resolution());
        assert_eq!(s.pressure_adc, c.adc_from_pressure(p));
        assert_eq!(s.supply_pressure_adc, c.adc_from_supply_pressure(0.7));
        assert!(c.force(s.load_cell_adc) >= 0.0);
    }

    #[test]
    fn adc_noise_has_the_requested_std() {
        let mut b = board(BoardConfig {
            adc_noise: 2.0,
            seed: 9,
            ..Default::default()
        });
        let n = 4000;
        let xs: Vec<f64> = (0..n)
            .map(|_| b.sensor_packet().supply_pressure_adc as f64)
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((std - 2.0).abs() < 0.15, "std {std}");
        let s = Calibration::default().supply_sensor;
        let ideal = s.zero_adc + 0.7 / s.mpa_per_count;
        assert!((mean - ideal).abs() < 0.15, "mean {mean} vs {ideal}");
    }

    /// 12 ms = 3 periods: three unanswered packets trip the watchdog in the step that starts
    /// 12 ms after the last valid command; the outputs are safe for that whole period.
    #[test]
    fn watchdog_trips_after_three_missed_commands() {
        let (mut b, mut h) = running_12ms();
        let mut tripped_at = None;
        for k in 1..=5 {
            b.sensor_packet(); // unanswered
            b.step();
            if tripped_at.is_none() && b.watchdog_latched() {
                tripped_at = Some(k);
            }
        }
        assert_eq!(tripped_at, Some(3));
        assert_eq!(b.outputs().enable, 0);
        assert_eq!((b.outputs().pressure, b.outputs().torque), (0.0, 0.0));
        assert_eq!(b.counters().watchdog_trips, 1);
        let s = b.sensor_packet();
        assert_ne!(s.faults & faults::WATCHDOG, 0);
        assert_ne!(s.status & status::WATCHDOG_TRIPPED, 0);
        assert_eq!(
            s.status & (status::VALVE_ENABLED | status::DRIVER_ENABLED),
            0
        );
        // Latched: commands with enables set keep the outputs safe...
        b.step();
        for _ in 0..3 {
            h.period(&mut b, BOTH, 0.3, 5.0);
        }
        assert!(b.watchdog_latched());
        assert_eq!(b.outputs().enable, 0);
        // ... until one with enables off is applied.
        h.period(&mut b, 0, 0.0, 0.0);
        h.period(&mut b, BOTH, 0.3, 5.0);
        assert!(!b.watchdog_latched());
        assert_eq!(b.outputs().enable, BOTH);
    }

    /// The default watchdog: nine missed commands in a row do not trip it, ten do.
    #[test]
    fn the_default_watchdog_trips_after_ten_missed_commands() {
        let (mut b, mut h) = running();
        for _ in 0..9 {
            b.sensor_packet();
            b.step();
        }
        assert!(!b.watchdog_latched());
        h.period(&mut b, BOTH, 0.3, 5.0);
        for k in 1..=10 {
            b.sensor_packet();
            b.step();
            assert_eq!(b.watchdog_latched(), k == 10, "after {k} missed commands");
        }
    }

    /// Two missed commands in a row do not trip it.
    #[test]
    fn watchdog_tolerates_two_missed_commands() {
        let (mut b, mut h) = running_12ms();
        for _ in 0..10 {
            b.sensor_packet();
            b.step();
            b.sensor_packet();
            b.step();
            h.period(&mut b, BOTH, 0.3, 5.0);
        }
        assert!(!b.watchdog_latched());
        assert_eq!(b.counters().watchdog_trips, 0);
    }

    #[test]
    fn estop_vents_and_disables_within_the_period() {
        let (mut b, mut h) = running();
        b.set_estop(true);
        // At once, before the next period is integrated.
        assert_eq!((b.outputs().pressure, b.outputs().torque), (0.0, 0.0));
        assert_eq!(b.outputs().enable, 0);
        let s = b.sensor_packet();
        assert_ne!(s.inputs & inputs::ESTOP, 0);
        assert_ne!(s.status & status::ESTOP_LATCHED, 0);
        assert_ne!(s.faults & faults::ESTOP, 0);
        // The host keeps commanding: nothing applies; enables off while pressed does not clear.
        let cmd = h.command(&s, BOTH, 0.3, 5.0);
        b.receive(&cmd.encode(), b.board_time_us()).unwrap();
        b.step();
        h.period(&mut b, 0, 0.0, 0.0);
        assert!(b.estop_latched());
        assert_eq!(b.outputs().enable, 0);
        // Released: still latched until a command with enables off.
        b.set_estop(false);
        h.period(&mut b, BOTH, 0.3, 5.0);
        assert!(b.estop_latched());
        assert_eq!(b.outputs().enable, 0);
        let s = h.period(&mut b, 0, 0.0, 0.0);
        assert_ne!(s.faults & faults::ESTOP, 0); // sampled before the clearing command
        h.period(&mut b, BOTH, 0.3, 5.0);
        assert!(!b.estop_latched());
        assert_eq!(b.outputs().enable, BOTH);
        assert_eq!(b.counters().estop_presses, 1);
    }

    #[test]
    fn stale_duplicate_and_out_of_order_commands_are_rejected() {
        let (mut b, mut h) = running();
        let newest = b.sensor_packet();
        let base = newest.sequence;
        // Answers 4 packets back with max age 3: stale, BAD_COMMAND reported once.
        let mut old = newest;
        old.sequence = base - 4;
        let cmd = h.command(&old, BOTH, 0.5, 50.0);
        assert_eq!(
            b.receive(&cmd.encode(), b.board_time_us()),
            Err(Rejection::Stale {
                answers: base - 4,
                newest: Some(base),
                max_age: 3
            })
        );
        // Answers a packet not yet sent: stale too.
        let mut future = newest;
        future.sequence = base + 1;
        let cmd = h.command(&future, BOTH, 0.5, 50.0);
        assert!(matches!(
            b.receive(&cmd.encode(), b.board_time_us()),
            Err(Rejection::Stale { .. })
        ));
        // 3 back is still fresh.
        let mut ok = newest;
        ok.sequence = base - 3;
        let good = h.command(&ok, BOTH, 0.2, 1.0);
        b.receive(&good.encode(), b.board_time_us()).unwrap();
        // The same datagram again: a duplicate (no fault); an older sequence: out of order.
        assert_eq!(
            b.receive(&good.encode(), b.board_time_us()),
            Err(Rejection::Duplicate {
                sequence: good.sequence
            })
        );
        let mut older = good;
        older.sequence -= 2;
        assert_eq!(
            b.receive(&older.encode(), b.board_time_us()),
            Err(Rejection::OutOfOrder {
                sequence: good.sequence - 2,
                last: good.sequence
            })
        );
        b.step();
        assert_eq!(b.outputs().answers, Some(base - 3));
        assert_eq!(b.outputs().answers_age, Some(3));
        let c = b.counters();
        assert_eq!((c.stale, c.duplicates, c.out_of_order), (2, 1, 1));
        let s = b.sensor_packet();
        assert_ne!(s.faults & faults::BAD_COMMAND, 0);
        b.step();
        assert_eq!(b.sensor_packet().faults & faults::BAD_COMMAND, 0);
    }

    #[test]
    fn malformed_datagrams_are_counted_by_kind() {
        let (mut b, mut h) = running();
        let s = b.sensor_packet();
        let good = h.command(&s, BOTH, 0.3, 5.0).encode();
        let mut crc = good;
        crc[21] ^= 1;
        let mut version = good;
        version[4] = 9;
        reseal(&mut version);
        let mut magic = good;
        magic[1] = 0;
        reseal(&mut magic);
        let now = b.board_time_us();
        for bytes in [
            &good[..5],
            &crc[..],
            &version[..],
            &magic[..],
            &s.encode()[..],
        ] {
            let r = b.receive(bytes, now);
            assert!(matches!(r, Err(Rejection::Decode(_))), "{r:?}");
            assert!(!r.unwrap_err().is_well_formed());
        }
        let c = b.counters();
        assert_eq!(
            (
                c.rejected_length,
                c.rejected_crc,
                c.rejected_version,
                c.rejected_magic,
                c.rejected_kind
            ),
            (1, 1, 1, 1, 1)
        );
        b.receive(&good, now).unwrap();
    }

    #[test]
    fn reboot_restarts_sequence_and_time_and_holds_outputs_safe() {
        let (mut b, mut h) = running();
        let before = b.sensor_packet();
        assert!(before.sequence > 0 && before.board_time_us > 0);
        let run_time = b.run_time_us();
        b.reboot();
        assert_eq!(b.outputs().enable, 0);
        assert_eq!((b.outputs().pressure, b.outputs().torque), (0.0, 0.0));
        let s = b.sensor_packet();
        assert_eq!((s.sequence, s.board_time_us), (0, 0));
        assert_ne!(s.status & status::BOOTED, 0);
        assert_ne!(s.faults & faults::WATCHDOG, 0);
        assert_eq!(b.run_time_us(), run_time);
        // A command answering a packet from before the reboot is stale.
        let cmd = h.command(&before, 0, 0.0, 0.0);
        assert!(matches!(
            b.receive(&cmd.encode(), 0),
            Err(Rejection::Stale { .. })
        ));
        // Re-armed by an answer to the new packet 0 with enables off.
        let cmd = h.command(&s, 0, 0.0, 0.0);
        b.receive(&cmd.encode(), 0).unwrap();
        b.step();
        assert!(!b.booted() && !b.watchdog_latched());
        let s = h.period(&mut b, BOTH, 0.3, 5.0);
        assert_eq!((s.sequence, s.board_time_us), (1, 4000));
        assert_eq!(b.outputs().enable, BOTH);
    }

    /// With a 10 ms delay a command received at t takes effect at t + 10 ms, inside the
    /// period that contains that instant.
    #[test]
    fn transport_delay() {
        let mut b = board(BoardConfig {
            delay_ms: 10.0,
            ..Default::default()
        });
        let mut h = Host { sequence: 0 };
        let s = b.sensor_packet();
        b.receive(&h.command(&s, 0, 0.0, 0.0).encode(), 0).unwrap();
        b.step(); // 0 -> 4 ms
        b.step(); // 4 -> 8 ms
        assert!(b.booted());
        b.step(); // 8 -> 12 ms: applied at 10 ms
        assert!(!b.booted());
        // A 0.4 MPa command at 12 ms (plus two fillers to feed the watchdog).
        let s = b.sensor_packet();
        b.receive(&h.command(&s, BOTH, 0.4, 0.0).encode(), 12_000)
            .unwrap();
        for t in [16_000, 20_000] {
            b.step();
            assert_eq!(b.outputs().enable, 0, "not yet at {t} us");
            let s = b.sensor_packet();
            b.receive(&h.command(&s, BOTH, 0.4, 0.0).encode(), t)
                .unwrap();
        }
        b.step(); // 20 -> 24 ms: the 12 ms command applies at 22 ms
        assert_eq!(b.outputs().enable, BOTH);
        assert!((b.outputs().pressure - 0.4).abs() < 1e-4);
    }

    #[test]
    fn limit_switches() {
        let mut b = board(BoardConfig::default());
        b.plant.set_state(-3.6, 0.0, 0.0);
        let s = b.sensor_packet();
        assert_eq!(
            s.inputs & (inputs::LIMIT_LOW | inputs::LIMIT_HIGH),
            inputs::LIMIT_LOW
        );
        assert_ne!(s.faults & faults::LIMIT_SWITCH, 0);
        b.plant.set_state(7.0, 0.0, 0.0);
        assert_eq!(
            b.sensor_packet().inputs & inputs::LIMIT_HIGH,
            inputs::LIMIT_HIGH
        );
        b.plant.set_state(1.0, 0.0, 0.0);
        assert_eq!(b.sensor_packet().faults & faults::LIMIT_SWITCH, 0);
    }

    #[test]
    fn config_errors_name_the_flag() {
        let cases = [
            (
                BoardConfig {
                    rate_hz: 0.0,
                    ..Default::default()
                },
                "rate",
            ),
            (
                BoardConfig {
                    watchdog_ms: 2.0,
                    ..Default::default()
                },
                "watchdog-ms",
            ),
            (
                BoardConfig {
                    delay_ms: -1.0,
                    ..Default::default()
                },
                "delay-ms",
            ),
            (
                BoardConfig {
                    adc_noise: f64::NAN,
                    ..Default::default()
                },
                "adc-noise",
            ),
            (
                BoardConfig {
                    limit_low: 7.0,
                    ..Default::default()
                },
                "limit-low, limit-high",
            ),
        ];
        for (cfg, key) in cases {
            let e = cfg.validate().unwrap_err();
            let got = match &e {
                ParamError::OutOfRange { key, .. } | ParamError::Inconsistent { key, .. } => key,
                other => panic!("{other}"),
            };
            assert_eq!(got, key, "{e}");
        }
        BoardConfig::default().validate().unwrap();
    }
}
