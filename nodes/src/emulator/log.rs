//! The emulator's `--log` file: one JSON object per period, buffered by the caller.

use super::board::{Board, BoardCounters};
use super::link::LinkCounters;
use super::run::RunCounters;
use serde::Serialize;
use std::io::Write;

/// One period of the emulator, after its step and sensor packet.
#[derive(Debug, Serialize)]
pub struct LogRecord<'a> {
    /// Run time since the emulator started [s].
    pub t: f64,
    /// Board time [us] (restarts at 0 after a reboot).
    pub board_time_us: u64,
    /// The sensor packet built this period; `null` while the board is stalled.
    pub sequence: Option<u32>,
    /// Regulator set pressure on the output, after the D/A [MPa].
    pub regulator_mpa: f64,
    /// Motor torque at the joint on the output, after the D/A [N m].
    pub motor_nm: f64,
    pub regulator_dac: u16,
    pub motor_dac: u16,
    /// Enables in force (bit 0 valve, bit 1 driver).
    pub enable: u8,
    /// The sensor sequence the command in force answered.
    pub answers: Option<u32>,
    /// Its age in packets when the board accepted it.
    pub answers_age: Option<u32>,
    /// The host's sequence of the command in force.
    pub command_sequence: Option<u32>,
    /// True joint angle [rad], velocity [rad/s], PAM pressure [MPa].
    pub theta: f64,
    pub theta_dot: f64,
    pub pressure: f64,
    /// The wire's true tension [N]: what the load cell reads, before its A/D.
    pub wire_force_n: f64,
    /// The PAM torque the joint receives [N m].
    pub pam_torque_nm: f64,
    /// The motor torque the joint received over the period that ends now [N m] (after the
    /// simulated motor's limit).
    pub motor_applied_nm: f64,
    pub inputs: u16,
    pub status: u16,
    pub faults: u32,
    pub board: &'a BoardCounters,
    pub link: &'a LinkCounters,
    pub run: &'a RunCounters,
}

impl<'a> LogRecord<'a> {
    /// The record of the board's current state; `bits` are the (inputs, status, faults) of
    /// the packet built this period, or of the board now if none was.
    pub fn new(
        board: &'a Board,
        link: &'a LinkCounters,
        run: &'a RunCounters,
        sequence: Option<u32>,
        bits: (u16, u16, u32),
    ) -> Self {
        let o = board.outputs();
        let (theta, theta_dot, pressure) = board.true_state();
        let torques = board.true_torques();
        Self {
            t: board.run_time_us() as f64 * 1e-6,
            board_time_us: board.board_time_us(),
            sequence,
            regulator_mpa: o.pressure,
            motor_nm: o.torque,
            regulator_dac: o.regulator_dac,
            motor_dac: o.motor_dac,
            enable: o.enable,
            answers: o.answers,
            answers_age: o.answers_age,
            command_sequence: o.command_sequence,
            theta,
            theta_dot,
            pressure,
            wire_force_n: torques.wire_force,
            pam_torque_nm: torques.pam,
            motor_applied_nm: torques.motor,
            inputs: bits.0,
            status: bits.1,
            faults: bits.2,
            board: board.counters(),
            link,
            run,
        }
    }

    /// Writes the record as one line.
    pub fn write_line(&self, w: &mut impl Write) -> std::io::Result<()> {
        serde_json::to_writer(&mut *w, self)?;
        w.write_all(b"\n")
    }
}
