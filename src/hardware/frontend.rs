//! The control PC's side of the board protocol, sans I/O: datagrams in, samples out; a
//! decision in, a command datagram out. It keeps the sequence (duplicates, reordering,
//! gaps, reboots), turns raw counts into SI through the calibration, estimates the velocity
//! from the encoder, and makes the host-side time monotonic across board reboots.

use super::calibration::Calibration;
use super::protocol::{self, CommandPacket, DecodeError, SensorPacket, COMMAND_PACKET_LEN};
use super::velocity::VelocityEstimator;
use crate::model::{ModelParams, PamMap};
use crate::plant::Measurement;
use crate::safety::{Decision, SensorSnapshot};

/// How far behind the newest sequence number a packet may arrive and still count as
/// reordered; further behind, the board has restarted.
pub const REORDER_WINDOW: u32 = 64;

/// One accepted sensor packet, in SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardSample {
    pub measurement: Measurement,
    pub snapshot: SensorSnapshot,
    /// The board's sequence number of this packet, and its board time [µs].
    pub sequence: u32,
    pub board_time_us: u64,
    pub supply_pressure: f64,
    pub status: u16,
}

/// Why a datagram was not taken as a sample.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Dropped {
    #[error("malformed datagram: {0}")]
    Malformed(#[from] DecodeError),
    #[error("duplicate of sensor packet {0}")]
    Duplicate(u32),
    #[error("sensor packet {got} arrived after {newest}")]
    OutOfOrder { got: u32, newest: u32 },
}

/// Counts of what arrived.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkCounters {
    pub accepted: u64,
    pub malformed: u64,
    pub bad_crc: u64,
    pub bad_version: u64,
    pub duplicates: u64,
    pub out_of_order: u64,
    /// Sensor packets never seen (sequence gaps).
    pub lost: u64,
    pub reboots: u64,
    /// Datagrams from an address that is not the board's (never decoded).
    pub foreign: u64,
    pub commands_sent: u64,
    /// Sensor packets saying the board rejected a command (`faults::BAD_COMMAND`): counted,
    /// not a fault (the board ignored that command and kept the one before).
    pub commands_rejected: u64,
}

/// The board's fault bits that make the arm unsafe: all but `BAD_COMMAND`, which reports a
/// datagram the board refused (a stale or corrupted command on a lossy link), not a state
/// of the arm.
pub const UNSAFE_FAULTS: u32 = !protocol::faults::BAD_COMMAND;

/// The host's end of the link.
#[derive(Debug, Clone)]
pub struct BoardFrontEnd {
    cal: Calibration,
    pam: PamMap,
    velocity: VelocityEstimator,
    newest: Option<(u32, u64)>,
    /// Added to board time [µs] so that host-side time never goes back.
    offset_us: u64,
    first_us: Option<u64>,
    tx_sequence: u32,
    applied: crate::plant::Command,
    pub counters: LinkCounters,
}

impl BoardFrontEnd {
    /// `cal` and `model` are assumed validated; an invalid cutoff falls back to the default.
    pub fn new(cal: &Calibration, model: &ModelParams, velocity_cutoff_hz: f64) -> Self {
        Self {
            cal: *cal,
            pam: PamMap::new(&model.pam),
            velocity: VelocityEstimator::new(velocity_cutoff_hz).unwrap_or_else(|_| {
                VelocityEstimator::new(super::velocity::DEFAULT_CUTOFF_HZ)
                    .expect("the default cutoff is valid")
            }),
            newest: None,
            offset_us: 0,
            first_us: None,
            tx_sequence: 0,
            applied: crate::plant::Command::SAFE,
            counters: LinkCounters::default(),
        }
    }

    /// Counts a datagram from another address than the board's.
    pub fn foreign(&mut self) {
        self.counters.foreign += 1;
    }

    /// Takes one datagram from the board.
    pub fn accept(&mut self, bytes: &[u8]) -> Result<BoardSample, Dropped> {
        let p = match SensorPacket::decode(bytes) {
            Ok(p) => p,
            Err(e) => {
                self.counters.malformed += 1;
                match e {
                    DecodeError::BadCrc { .. } => self.counters.bad_crc += 1,
                    DecodeError::BadVersion { .. } => self.counters.bad_version += 1,
                    _ => {}
                }
                return Err(e.into());
            }
        };
        let booted = p.status & protocol::status::BOOTED != 0;
        let mut rebooted = false;
        if let Some((seq, board_us)) = self.newest {
            if p.sequence == seq && !booted {
                self.counters.duplicates += 1;
                return Err(Dropped::Duplicate(p.sequence));
            }
            // A reboot restarts the sequence: announced by BOOTED, or (when the first packets
            // after it were lost, or a keep-alive re-armed the board before the host saw one)
            // a sequence far behind the newest. A little behind is a reordered packet.
            let restarted = p.sequence < seq && (booted || seq - p.sequence > REORDER_WINDOW);
            if restarted {
                // Host time carries on from where the old board time stopped.
                self.offset_us += board_us.saturating_sub(p.board_time_us) + 4000;
                self.velocity.reset();
                self.counters.reboots += 1;
                rebooted = true;
            } else if p.sequence < seq || (booted && p.sequence == seq) {
                self.counters.out_of_order += 1;
                return Err(Dropped::OutOfOrder {
                    got: p.sequence,
                    newest: seq,
                });
            } else {
                self.counters.lost += u64::from(p.sequence - seq - 1);
            }
        }
        self.newest = Some((p.sequence, p.board_time_us));
        self.counters.accepted += 1;
        if p.faults & protocol::faults::BAD_COMMAND != 0 {
            self.counters.commands_rejected += 1;
        }
        let host_us = p.board_time_us + self.offset_us;
        let first = *self.first_us.get_or_insert(host_us);
        let time = (host_us - first) as f64 * 1e-6;
        let theta = self.cal.angle(p.encoder_count);
        let theta_dot = self.velocity.update(host_us, theta);
        let force = self.cal.force(p.load_cell_adc);
        let measurement = Measurement {
            time,
            theta,
            theta_dot,
            pressure: self.cal.pressure(p.pressure_adc),
            pressure_command: self.applied.pressure,
            force,
            pam_torque: self.cal.pam_torque(p.load_cell_adc),
            motor_torque: self.applied.motor_torque,
            contraction: self.pam.contraction(theta),
        };
        let inputs = p.inputs;
        let snapshot = SensorSnapshot {
            time,
            theta,
            theta_dot,
            estop: inputs & protocol::inputs::ESTOP != 0,
            limit_low: inputs & protocol::inputs::LIMIT_LOW != 0,
            limit_high: inputs & protocol::inputs::LIMIT_HIGH != 0,
            board_faults: p.faults & UNSAFE_FAULTS,
            rebooted,
        };
        Ok(BoardSample {
            measurement,
            snapshot,
            sequence: p.sequence,
            board_time_us: p.board_time_us,
            supply_pressure: self.cal.supply_pressure(p.supply_pressure_adc),
            status: p.status,
        })
    }

    /// The command datagram answering the newest sensor packet (a keep-alive).
    pub fn command(&mut self, d: &Decision) -> [u8; COMMAND_PACKET_LEN] {
        let (answers, board_us) = self.newest.unwrap_or((0, 0));
        self.command_for(d, answers, board_us)
    }

    /// The command datagram answering the sensor packet `answers` (sent at `board_us`): the
    /// one the decision was made for, even if a newer packet has arrived since.
    pub fn command_for(
        &mut self,
        d: &Decision,
        answers: u32,
        board_us: u64,
    ) -> [u8; COMMAND_PACKET_LEN] {
        let regulator_dac = self.cal.regulator_dac(d.command.pressure).code;
        let motor_dac = self.cal.motor_dac(d.command.motor_torque).code;
        self.applied = crate::plant::Command {
            pressure: if d.valve {
                self.cal.pressure_from_dac(regulator_dac)
            } else {
                0.0
            },
            motor_torque: if d.driver {
                self.cal.torque_from_dac(motor_dac)
            } else {
                0.0
            },
        };
        let mut enable = 0;
        if d.valve {
            enable |= protocol::enable::VALVE;
        }
        if d.driver {
            enable |= protocol::enable::DRIVER;
        }
        self.tx_sequence = self.tx_sequence.wrapping_add(1);
        self.counters.commands_sent += 1;
        CommandPacket {
            sequence: self.tx_sequence,
            board_time_us: board_us,
            regulator_dac,
            motor_dac,
            enable,
            answers,
        }
        .encode()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hardware::protocol::status;

    fn packet(seq: u32, us: u64, status: u16) -> [u8; super::super::SENSOR_PACKET_LEN] {
        SensorPacket {
            sequence: seq,
            board_time_us: us,
            encoder_count: 1000,
            load_cell_adc: 3000,
            pressure_adc: 9000,
            supply_pressure_adc: 40000,
            inputs: 0,
            status,
            faults: 0,
        }
        .encode()
    }

    fn front() -> BoardFrontEnd {
        BoardFrontEnd::new(&Calibration::default(), &ModelParams::default(), 40.0)
    }

    #[test]
    fn duplicates_reordering_gaps_and_a_reboot() {
        let mut f = front();
        assert_eq!(
            f.accept(&packet(0, 0, status::BOOTED))
                .unwrap()
                .snapshot
                .time,
            0.0
        );
        assert!(!f.accept(&packet(1, 4000, 0)).unwrap().snapshot.rebooted);
        assert_eq!(f.accept(&packet(1, 4000, 0)), Err(Dropped::Duplicate(1)));
        // 3 arrives before 2: 2 is late, not a reboot.
        f.accept(&packet(3, 12000, 0)).unwrap();
        assert_eq!(
            f.accept(&packet(2, 8000, 0)),
            Err(Dropped::OutOfOrder { got: 2, newest: 3 })
        );
        assert_eq!(f.counters.lost, 1);
        // A reboot: the sequence and board time restart, BOOTED; host time goes on.
        let s = f.accept(&packet(0, 0, status::BOOTED)).unwrap();
        assert!(s.snapshot.rebooted);
        assert!(
            (s.snapshot.time - 0.016).abs() < 1e-9,
            "{}",
            s.snapshot.time
        );
        let s = f.accept(&packet(1, 4000, 0)).unwrap();
        assert!((s.snapshot.time - 0.020).abs() < 1e-9 && !s.snapshot.rebooted);
        assert_eq!(
            (
                f.counters.reboots,
                f.counters.duplicates,
                f.counters.out_of_order
            ),
            (1, 1, 1)
        );
        // A reboot whose BOOTED packets were not seen: far behind is a restart too.
        for k in 2..200 {
            f.accept(&packet(k, k as u64 * 4000, 0)).unwrap();
        }
        let s = f.accept(&packet(5, 20000, 0)).unwrap();
        assert!(s.snapshot.rebooted);
        assert_eq!(f.counters.reboots, 2);
        let mut bad = packet(6, 24000, 0);
        bad[10] ^= 0xff;
        assert!(matches!(
            f.accept(&bad),
            Err(Dropped::Malformed(DecodeError::BadCrc { .. }))
        ));
        assert_eq!((f.counters.malformed, f.counters.bad_crc), (1, 1));
    }

    #[test]
    fn a_command_answers_the_sample_it_was_decided_for() {
        use crate::safety::{GuardStatus, Limited, Mode};
        let mut f = front();
        f.accept(&packet(0, 0, 0)).unwrap();
        f.accept(&packet(1, 4000, 0)).unwrap();
        let d = Decision {
            command: crate::plant::Command {
                pressure: 0.3,
                motor_torque: -20.0,
            },
            valve: true,
            driver: true,
            status: GuardStatus {
                mode: Mode::Running,
                limited: Limited(0),
                refused_pressure: false,
                refused_motor: false,
            },
        };
        let c = CommandPacket::decode(&f.command_for(&d, 0, 0)).unwrap();
        assert_eq!((c.answers, c.enable), (0, 3));
        let cal = Calibration::default();
        assert!((cal.pressure_from_dac(c.regulator_dac) - 0.3).abs() < 1e-4);
        assert!((cal.torque_from_dac(c.motor_dac) + 20.0).abs() < 0.01);
        assert_eq!(CommandPacket::decode(&f.command(&d)).unwrap().answers, 1);
    }
}
