//! The UDP wire protocol between the control PC and the I/O board (docs/hardware-protocol.md
//! is the normative description; this module is its reference implementation).
//!
//! Little-endian, fixed-size datagrams: a 20-byte header, a payload, and a CRC-32/ISO-HDLC
//! ([`crc32`]) of every preceding byte as the last 4 bytes. The board sends a
//! [`SensorPacket`] every period (250 Hz); the host answers each one with a
//! [`CommandPacket`]. Encoding and decoding allocate nothing.
//!
//! | offset | size | field                                    |
//! |-------:|-----:|------------------------------------------|
//! | 0      | 4    | magic `u32` = [`MAGIC`] (bytes `PEPB`)   |
//! | 4      | 2    | protocol version `u16` = [`PROTOCOL_VERSION`] |
//! | 6      | 1    | kind `u8`: 1 sensor, 2 command           |
//! | 7      | 1    | flags `u8`: reserved, sent as 0, ignored |
//! | 8      | 4    | sequence `u32`                           |
//! | 12     | 8    | board time [us] `u64`                    |

use super::crc::crc32;

/// `b"PEPB"` read as a little-endian `u32`: the bytes on the wire are `50 45 50 42`.
pub const MAGIC: u32 = u32::from_le_bytes(*b"PEPB");
/// The version this implementation speaks.
pub const PROTOCOL_VERSION: u16 = 1;
/// The header's length [bytes].
pub const HEADER_LEN: usize = 20;
/// The CRC trailer's length [bytes].
pub const CRC_LEN: usize = 4;
/// A sensor packet's length [bytes].
pub const SENSOR_PACKET_LEN: usize = 44;
/// A command packet's length [bytes].
pub const COMMAND_PACKET_LEN: usize = 36;

/// The `kind` byte of the header.
pub mod kind {
    /// Board -> host: a [`SensorPacket`](super::SensorPacket).
    pub const SENSOR: u8 = 1;
    /// Host -> board: a [`CommandPacket`](super::CommandPacket).
    pub const COMMAND: u8 = 2;
}

/// Bits of [`SensorPacket::inputs`]: the board's digital inputs, 1 = active.
pub mod inputs {
    /// The emergency stop is pressed.
    pub const ESTOP: u16 = 1 << 0;
    /// The lower limit switch is made (the joint is at its low end).
    pub const LIMIT_LOW: u16 = 1 << 1;
    /// The upper limit switch is made.
    pub const LIMIT_HIGH: u16 = 1 << 2;
}

/// Bits of [`SensorPacket::status`]: the board's state.
pub mod status {
    /// The board has (re)booted and no host has re-armed it yet (sequence restarted at 0).
    pub const BOOTED: u16 = 1 << 0;
    /// The watchdog has tripped and is latched: outputs are held safe.
    pub const WATCHDOG_TRIPPED: u16 = 1 << 1;
    /// The pressure regulator is driven from the command (off = vented, 0 MPa).
    pub const VALVE_ENABLED: u16 = 1 << 2;
    /// The motor driver is enabled (off = no current).
    pub const DRIVER_ENABLED: u16 = 1 << 3;
    /// An e-stop is latched: outputs are held safe until released and re-armed.
    pub const ESTOP_LATCHED: u16 = 1 << 4;
    /// The sender is the emulator (`pe_board_emulator`), not real hardware.
    pub const EMULATED: u16 = 1 << 15;
}

/// Bits of [`SensorPacket::faults`].
pub mod faults {
    /// No valid command for the watchdog period (latched, see `status::WATCHDOG_TRIPPED`).
    pub const WATCHDOG: u32 = 1 << 0;
    /// E-stop pressed or latched.
    pub const ESTOP: u32 = 1 << 1;
    /// An A/D converter reported an error (readings may be invalid).
    pub const ADC: u32 = 1 << 2;
    /// The motor driver reports a fault.
    pub const DRIVER: u32 = 1 << 3;
    /// Board or driver over-temperature.
    pub const OVER_TEMPERATURE: u32 = 1 << 4;
    /// A command was rejected (bad CRC, version, length or kind, or stale) since the last
    /// sensor packet. Reported once, then cleared.
    pub const BAD_COMMAND: u32 = 1 << 5;
    /// A limit switch is made.
    pub const LIMIT_SWITCH: u32 = 1 << 6;
}

/// Bits of [`CommandPacket::enable`].
pub mod enable {
    /// Drive the pressure regulator from `regulator_dac` (clear = vent, 0 MPa).
    pub const VALVE: u8 = 1 << 0;
    /// Enable the motor driver at `motor_dac` (clear = no current).
    pub const DRIVER: u8 = 1 << 1;
}

/// Why a datagram is not a valid packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("packet is {got} bytes, expected {expected}")]
    WrongLength { expected: usize, got: usize },
    #[error("bad magic {0:#010x}, expected {MAGIC:#010x} (\"PEPB\")")]
    BadMagic(u32),
    #[error("protocol version {got}, expected {expected}")]
    BadVersion { got: u16, expected: u16 },
    #[error("packet kind {got}, expected {expected}")]
    WrongKind { got: u8, expected: u8 },
    #[error("CRC mismatch: computed {computed:#010x}, packet carries {carried:#010x}")]
    BadCrc { computed: u32, carried: u32 },
}

/// The board's sensor readings, one per period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorPacket {
    /// Incremented per sensor packet; 0 after a (re)boot.
    pub sequence: u32,
    /// Board time [us] when the inputs were sampled; 0 at boot.
    pub board_time_us: u64,
    /// Encoder position [counts] (absolute, multi-turn).
    pub encoder_count: i32,
    /// Load cell A/D reading [counts].
    pub load_cell_adc: u16,
    /// PAM pressure sensor A/D reading [counts].
    pub pressure_adc: u16,
    /// Supply pressure sensor A/D reading [counts].
    pub supply_pressure_adc: u16,
    /// Digital inputs ([`inputs`] bits).
    pub inputs: u16,
    /// Board state ([`status`] bits).
    pub status: u16,
    /// Faults ([`faults`] bits).
    pub faults: u32,
}

/// The host's outputs for the board, one per sensor packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CommandPacket {
    /// The host's own counter, incremented per command.
    pub sequence: u32,
    /// The `board_time_us` of the sensor packet this answers (lets the board time the loop).
    pub board_time_us: u64,
    /// Pressure regulator D/A code.
    pub regulator_dac: u16,
    /// Motor current D/A code.
    pub motor_dac: u16,
    /// Output enables ([`enable`] bits).
    pub enable: u8,
    /// The `sequence` of the sensor packet this answers.
    pub answers: u32,
}

/// A little-endian cursor over a fixed buffer (bounds are fixed by the packet layout).
struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.buf[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
    }

    fn header(&mut self, kind: u8, sequence: u32, board_time_us: u64) {
        self.put(&MAGIC.to_le_bytes());
        self.put(&PROTOCOL_VERSION.to_le_bytes());
        self.put(&[kind, 0]);
        self.put(&sequence.to_le_bytes());
        self.put(&board_time_us.to_le_bytes());
    }

    /// Appends the CRC of everything written so far; the buffer must then be full.
    fn finish(mut self) {
        let crc = crc32(&self.buf[..self.at]);
        self.put(&crc.to_le_bytes());
        debug_assert_eq!(self.at, self.buf.len());
    }
}

fn u16_at(buf: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([buf[at], buf[at + 1]])
}

fn u32_at(buf: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([buf[at], buf[at + 1], buf[at + 2], buf[at + 3]])
}

fn u64_at(buf: &[u8], at: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&buf[at..at + 8]);
    u64::from_le_bytes(b)
}

/// Checks a datagram's framing in the documented order (CRC, magic, version, kind, length)
/// and returns `(sequence, board_time_us)`.
fn check_frame(
    buf: &[u8],
    expected_kind: u8,
    expected_len: usize,
) -> Result<(u32, u64), DecodeError> {
    if buf.len() < HEADER_LEN + CRC_LEN {
        return Err(DecodeError::WrongLength {
            expected: expected_len,
            got: buf.len(),
        });
    }
    // The CRC is the last 4 bytes whatever the length, so it is checked first: a corrupted
    // header is reported as a bad CRC, not as a bad version.
    let body = buf.len() - CRC_LEN;
    let computed = crc32(&buf[..body]);
    let carried = u32_at(buf, body);
    if computed != carried {
        return Err(DecodeError::BadCrc { computed, carried });
    }
    let magic = u32_at(buf, 0);
    if magic != MAGIC {
        return Err(DecodeError::BadMagic(magic));
    }
    let version = u16_at(buf, 4);
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::BadVersion {
            got: version,
            expected: PROTOCOL_VERSION,
        });
    }
    if buf[6] != expected_kind {
        return Err(DecodeError::WrongKind {
            got: buf[6],
            expected: expected_kind,
        });
    }
    if buf.len() != expected_len {
        return Err(DecodeError::WrongLength {
            expected: expected_len,
            got: buf.len(),
        });
    }
    Ok((u32_at(buf, 8), u64_at(buf, 12)))
}

impl SensorPacket {
    /// The packet's bytes on the wire.
    pub fn encode(&self) -> [u8; SENSOR_PACKET_LEN] {
        let mut buf = [0u8; SENSOR_PACKET_LEN];
        let mut w = Writer {
            buf: &mut buf,
            at: 0,
        };
        w.header(kind::SENSOR, self.sequence, self.board_time_us);
        w.put(&self.encoder_count.to_le_bytes()); // 20
        w.put(&self.load_cell_adc.to_le_bytes()); // 24
        w.put(&self.pressure_adc.to_le_bytes()); // 26
        w.put(&self.supply_pressure_adc.to_le_bytes()); // 28
        w.put(&self.inputs.to_le_bytes()); // 30
        w.put(&self.status.to_le_bytes()); // 32
        w.put(&[0, 0]); // 34: reserved, aligns `faults`
        w.put(&self.faults.to_le_bytes()); // 36
        w.finish(); // 40: CRC
        buf
    }

    /// Parses a datagram; any framing error is reported, nothing is guessed.
    pub fn decode(buf: &[u8]) -> Result<Self, DecodeError> {
        let (sequence, board_time_us) = check_frame(buf, kind::SENSOR, SENSOR_PACKET_LEN)?;
        Ok(Self {
            sequence,
            board_time_us,
            encoder_count: u32_at(buf, 20) as i32,
            load_cell_adc: u16_at(buf, 24),
            pressure_adc: u16_at(buf, 26),
            supply_pressure_adc: u16_at(buf, 28),
            inputs: u16_at(buf, 30),
            status: u16_at(buf, 32),
            faults: u32_at(buf, 36),
        })
    }
}

impl CommandPacket {
    /// The packet's bytes on the wire.
    pub fn encode(&self) -> [u8; COMMAND_PACKET_LEN] {
        let mut buf = [0u8; COMMAND_PACKET_LEN];
        let mut w = Writer {
            buf: &mut buf,
            at: 0,
        };
        w.header(kind::COMMAND, self.sequence, self.board_time_us);
        w.put(&self.regulator_dac.to_le_bytes()); // 20
        w.put(&self.motor_dac.to_le_bytes()); // 22
        w.put(&[self.enable, 0, 0, 0]); // 24: enable, 25..28 reserved
        w.put(&self.answers.to_le_bytes()); // 28
        w.finish(); // 32: CRC
        buf
    }

    /// Parses a datagram; any framing error is reported, nothing is guessed.
    pub fn decode(buf: &[u8]) -> Result<Self, DecodeError> {
        let (sequence, board_time_us) = check_frame(buf, kind::COMMAND, COMMAND_PACKET_LEN)?;
        Ok(Self {
            sequence,
            board_time_us,
            regulator_dac: u16_at(buf, 20),
            motor_dac: u16_at(buf, 22),
            enable: buf[24],
            answers: u32_at(buf, 28),
        })
    }
}

/// Re-computes the CRC trailer of a datagram in place (for tests and fault injection that
/// alter a field but want the packet to pass the CRC check). Does nothing to a datagram
/// shorter than the trailer.
pub fn reseal(buf: &mut [u8]) {
    if buf.len() < CRC_LEN {
        return;
    }
    let body = buf.len() - CRC_LEN;
    let crc = crc32(&buf[..body]);
    buf[body..].copy_from_slice(&crc.to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample_sensor() -> SensorPacket {
        SensorPacket {
            sequence: 0x0102_0304,
            board_time_us: 0x1122_3344_5566_7788,
            encoder_count: -12345,
            load_cell_adc: 0xA1A2,
            pressure_adc: 0xB1B2,
            supply_pressure_adc: 0xC1C2,
            inputs: inputs::ESTOP | inputs::LIMIT_HIGH,
            status: status::BOOTED | status::WATCHDOG_TRIPPED,
            faults: faults::WATCHDOG | faults::BAD_COMMAND,
        }
    }

    fn sample_command() -> CommandPacket {
        CommandPacket {
            sequence: 77,
            board_time_us: 4_000,
            regulator_dac: 1234,
            motor_dac: 32768,
            enable: enable::VALVE | enable::DRIVER,
            answers: 76,
        }
    }

    /// The byte offsets of docs/hardware-protocol.md.
    #[test]
    fn layout_matches_the_document() {
        let b = sample_sensor().encode();
        assert_eq!(&b[0..4], b"PEPB");
        assert_eq!(MAGIC, 0x4250_4550);
        assert_eq!(&b[4..6], &[1, 0]);
        assert_eq!(b[6], kind::SENSOR);
        assert_eq!(b[7], 0);
        assert_eq!(&b[8..12], &[0x04, 0x03, 0x02, 0x01]);
        assert_eq!(&b[12..20], &0x1122_3344_5566_7788u64.to_le_bytes());
        assert_eq!(&b[20..24], &(-12345i32).to_le_bytes());
        assert_eq!(&b[24..26], &[0xA2, 0xA1]);
        assert_eq!(&b[26..28], &[0xB2, 0xB1]);
        assert_eq!(&b[28..30], &[0xC2, 0xC1]);
        assert_eq!(&b[30..32], &[0x05, 0]);
        assert_eq!(&b[32..34], &[0x03, 0]);
        assert_eq!(&b[34..36], &[0, 0]);
        assert_eq!(&b[36..40], &[0x21, 0, 0, 0]);
        assert_eq!(&b[40..44], &crc32(&b[..40]).to_le_bytes());

        let c = sample_command().encode();
        assert_eq!(&c[0..4], b"PEPB");
        assert_eq!(c[6], kind::COMMAND);
        assert_eq!(&c[20..22], &1234u16.to_le_bytes());
        assert_eq!(&c[22..24], &32768u16.to_le_bytes());
        assert_eq!(&c[24..28], &[3, 0, 0, 0]);
        assert_eq!(&c[28..32], &76u32.to_le_bytes());
        assert_eq!(&c[32..36], &crc32(&c[..32]).to_le_bytes());
    }

    /// A fixed command packet, byte for byte, for firmware authors to test against.
    #[test]
    fn golden_command_bytes() {
        let c = CommandPacket {
            sequence: 1,
            board_time_us: 4000,
            regulator_dac: 0,
            motor_dac: 0x8000,
            enable: 0,
            answers: 1,
        };
        let hex: String = c.encode().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            hex,
            "504550420100020001000000a00f000000000000000000800000000001000000f58764ea"
        );
    }

    /// A fixed sensor packet, byte for byte (also in docs/hardware-protocol.md).
    #[test]
    fn golden_sensor_bytes() {
        let p = SensorPacket {
            sequence: 1,
            board_time_us: 4000,
            encoder_count: 10_000,
            load_cell_adc: 2000,
            pressure_adc: 6554,
            supply_pressure_adc: 47841,
            inputs: 0,
            status: status::EMULATED,
            faults: 0,
        };
        let hex: String = p.encode().iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            hex,
            "504550420100010001000000a00f00000000000010270000d0079a19e1ba00000080000000000000\
             71ad0943"
        );
    }

    #[test]
    fn every_decode_error() {
        let good = sample_sensor().encode();
        assert_eq!(SensorPacket::decode(&good), Ok(sample_sensor()));

        // Too short, and the right header with a wrong length.
        assert_eq!(
            SensorPacket::decode(&good[..10]),
            Err(DecodeError::WrongLength {
                expected: 44,
                got: 10
            })
        );
        let mut long = [0u8; 48];
        long[..40].copy_from_slice(&good[..40]);
        reseal(&mut long);
        assert_eq!(
            SensorPacket::decode(&long),
            Err(DecodeError::WrongLength {
                expected: 44,
                got: 48
            })
        );

        let mut bad = good;
        bad[25] ^= 0x40;
        let computed = crc32(&bad[..40]);
        assert_eq!(
            SensorPacket::decode(&bad),
            Err(DecodeError::BadCrc {
                computed,
                carried: u32_at(&good, 40)
            })
        );

        let mut bad = good;
        bad[0] = b'X';
        reseal(&mut bad);
        let magic = u32_at(&bad, 0);
        assert_eq!(
            SensorPacket::decode(&bad),
            Err(DecodeError::BadMagic(magic))
        );

        let mut bad = good;
        bad[4] = 2;
        reseal(&mut bad);
        assert_eq!(
            SensorPacket::decode(&bad),
            Err(DecodeError::BadVersion {
                got: 2,
                expected: 1
            })
        );

        let cmd = sample_command().encode();
        assert_eq!(
            SensorPacket::decode(&cmd),
            Err(DecodeError::WrongKind {
                got: 2,
                expected: 1
            })
        );
        assert_eq!(
            CommandPacket::decode(&good),
            Err(DecodeError::WrongKind {
                got: 1,
                expected: 2
            })
        );
    }

    #[test]
    fn messages_name_the_values() {
        let m = DecodeError::BadCrc {
            computed: 0xDEAD_BEEF,
            carried: 0x1234_5678,
        }
        .to_string();
        assert!(m.contains("0xdeadbeef") && m.contains("0x12345678"), "{m}");
        let m = DecodeError::BadMagic(0x1122_3344).to_string();
        assert!(m.contains("0x11223344") && m.contains("0x42504550"), "{m}");
        let m = DecodeError::BadVersion {
            got: 7,
            expected: 1,
        }
        .to_string();
        assert!(m.contains('7') && m.contains('1'), "{m}");
        let m = DecodeError::WrongLength {
            expected: 44,
            got: 3,
        }
        .to_string();
        assert!(m.contains("44") && m.contains('3'), "{m}");
        let m = DecodeError::WrongKind {
            got: 9,
            expected: 2,
        }
        .to_string();
        assert!(m.contains('9') && m.contains('2'), "{m}");
    }

    proptest! {
        #[test]
        fn sensor_round_trip(
            sequence: u32, board_time_us: u64, encoder_count: i32, load_cell_adc: u16,
            pressure_adc: u16, supply_pressure_adc: u16, inputs: u16, status: u16, faults: u32,
        ) {
            let p = SensorPacket {
                sequence, board_time_us, encoder_count, load_cell_adc, pressure_adc,
                supply_pressure_adc, inputs, status, faults,
            };
            prop_assert_eq!(SensorPacket::decode(&p.encode()), Ok(p));
        }

        #[test]
        fn command_round_trip(
            sequence: u32, board_time_us: u64, regulator_dac: u16, motor_dac: u16,
            enable: u8, answers: u32,
        ) {
            let p = CommandPacket { sequence, board_time_us, regulator_dac, motor_dac, enable, answers };
            prop_assert_eq!(CommandPacket::decode(&p.encode()), Ok(p));
        }

        /// A flipped byte anywhere is caught by the CRC.
        #[test]
        fn any_flipped_byte_fails(at in 0usize..SENSOR_PACKET_LEN, x in 1u8..=255) {
            let mut b = sample_sensor().encode();
            b[at] ^= x;
            let is_crc_error = matches!(
                SensorPacket::decode(&b),
                Err(DecodeError::BadCrc { .. })
            );
            prop_assert!(is_crc_error);
        }
    }
}
