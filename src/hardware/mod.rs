//! The real arm's I/O board: the UDP wire protocol, its checksum, the calibration from raw
//! counts to SI units, and a velocity estimate from the encoder angle.
//!
//! - [`protocol`]: sensor and command packets, encoded without allocation
//!   (docs/hardware-protocol.md is the normative description).
//! - [`crc`]: CRC-32/ISO-HDLC, the packets' trailer.
//! - [`calibration`]: counts <-> SI both ways (`params/hardware.yaml`).
//! - [`velocity`]: a filtered finite-difference velocity from encoder angles.
//!
//! Nothing here opens a socket or reads a clock: the bridge and the board emulator in
//! `nodes/` do the I/O and pass time in.

pub mod calibration;
pub mod crc;
pub mod frontend;
pub mod protocol;
pub mod velocity;

pub use calibration::{
    Calibration, DacCode, EncoderCalibration, LoadCellCalibration, MotorCalibration,
    RegulatorCalibration, SensorCalibration,
};
pub use protocol::{
    enable, faults, inputs, status, CommandPacket, DecodeError, SensorPacket, COMMAND_PACKET_LEN,
    MAGIC, PROTOCOL_VERSION, SENSOR_PACKET_LEN,
};
pub use velocity::VelocityEstimator;
