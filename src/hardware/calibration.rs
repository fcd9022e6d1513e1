//! The board's raw counts <-> SI units (`params/hardware.yaml`).
//!
//! The bridge turns sensor counts into SI ([`Calibration::angle`], [`Calibration::force`],
//! [`Calibration::pressure`], ...) and SI commands into D/A codes
//! ([`Calibration::regulator_dac`], [`Calibration::motor_dac`]); the board emulator uses the
//! inverses. All conversions are affine and allocate nothing.
//!
//! Conventions:
//! - An A/D converter of `adc_bits` bits reads codes `0 ..= 2^bits - 1`; a reading is
//!   `(adc - zero_adc) * per_count`.
//! - A D/A converter of `dac_bits` bits takes codes `0 ..= 2^bits - 1`; code `c` gives
//!   `at_zero + c (at_full_scale - at_zero) / 2^bits`. "Full scale" is the value at code
//!   `2^bits`, one LSB past the top code, as D/A data sheets define it: so a bipolar range
//!   such as -10 .. +10 A has exactly 0 A at mid-scale `2^(bits-1)`, and the top code gives
//!   full scale less one LSB.

use crate::model::params::{check_positive, check_range, ParamError};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// The joint encoder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderCalibration {
    /// Counts per joint revolution (after quadrature decoding and any gearing).
    pub counts_per_rev: u32,
    /// The count at theta = 0 (hanging) [counts].
    pub offset_counts: i32,
    /// +1 if counts increase with theta, -1 if they decrease.
    pub direction: i8,
}

/// The load cell on the PAM wire.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadCellCalibration {
    /// A/D resolution [bits], 8 ..= 16.
    pub adc_bits: u8,
    /// The reading at zero force [counts].
    pub zero_adc: f64,
    /// Sensitivity [N per count].
    pub newtons_per_count: f64,
    /// Pulley radius r [m]: PAM torque = r * wire force.
    pub pulley_radius: f64,
}

/// A pressure sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorCalibration {
    /// A/D resolution [bits], 8 ..= 16.
    pub adc_bits: u8,
    /// The reading at 0 MPa gauge [counts].
    pub zero_adc: f64,
    /// Sensitivity [MPa per count].
    pub mpa_per_count: f64,
}

/// The proportional pressure regulator's D/A channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegulatorCalibration {
    /// D/A resolution [bits], 8 ..= 16.
    pub dac_bits: u8,
    /// Regulator set pressure at code 0 [MPa].
    pub mpa_at_zero: f64,
    /// Regulator set pressure at full scale (code 2^bits) [MPa].
    pub mpa_at_full_scale: f64,
}

/// The motor driver's current-command D/A channel and the drive train.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorCalibration {
    /// D/A resolution [bits], 8 ..= 16.
    pub dac_bits: u8,
    /// Motor current at code 0 [A].
    pub amps_at_zero: f64,
    /// Motor current at full scale (code 2^bits) [A].
    pub amps_at_full_scale: f64,
    /// Motor torque constant k_t [N m / A] at the motor shaft.
    pub torque_constant: f64,
    /// Gear ratio n (motor turns per joint turn): joint torque = n k_t i.
    pub gear_ratio: f64,
}

/// Every calibration constant of the I/O board and its sensors and drives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    pub encoder: EncoderCalibration,
    pub load_cell: LoadCellCalibration,
    pub pressure_sensor: SensorCalibration,
    pub supply_sensor: SensorCalibration,
    pub regulator: RegulatorCalibration,
    pub motor: MotorCalibration,
}

impl Default for Calibration {
    /// A plausible rig (equal to `params/hardware.yaml`): a 5000-line encoder read in
    /// quadrature, a 0 .. 12.7 kN load cell, 0 .. 1 MPa pressure sensors with a 1 V offset on
    /// a 10 V A/D, a 0 .. 0.6 MPa regulator, a +-10 A driver, k_t = 0.3 N m/A and a 100:1
    /// gear (+-300 N m at the joint, the model's motor limit); 16-bit converters.
    fn default() -> Self {
        let pressure = SensorCalibration {
            adc_bits: 16,
            zero_adc: 6554.0,
            mpa_per_count: 1.7e-5,
        };
        Self {
            encoder: EncoderCalibration {
                counts_per_rev: 20_000,
                offset_counts: 0,
                direction: 1,
            },
            load_cell: LoadCellCalibration {
                adc_bits: 16,
                zero_adc: 2000.0,
                newtons_per_count: 0.2,
                pulley_radius: 0.025,
            },
            pressure_sensor: pressure,
            supply_sensor: pressure,
            regulator: RegulatorCalibration {
                dac_bits: 16,
                mpa_at_zero: 0.0,
                mpa_at_full_scale: 0.6,
            },
            motor: MotorCalibration {
                dac_bits: 16,
                amps_at_zero: -10.0,
                amps_at_full_scale: 10.0,
                torque_constant: 0.3,
                gear_ratio: 100.0,
            },
        }
    }
}

/// A D/A code and whether the request had to be clamped to the converter's range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DacCode {
    pub code: u16,
    /// The request was outside `[at_zero, at_full_scale]` or not finite.
    pub clamped: bool,
}

/// The highest code of an `bits`-bit converter.
fn top_code(bits: u8) -> f64 {
    ((1u32 << bits) - 1) as f64
}

/// An A/D reading to SI.
fn adc_to_value(adc: u16, zero: f64, per_count: f64) -> f64 {
    (adc as f64 - zero) * per_count
}

/// An SI value to the nearest A/D code, clamped to the converter's range (NaN -> 0).
fn value_to_adc(value: f64, bits: u8, zero: f64, per_count: f64) -> u16 {
    let c = (zero + value / per_count).round();
    if c.is_nan() {
        0
    } else {
        c.clamp(0.0, top_code(bits)) as u16
    }
}

/// A D/A channel `value = lo + code (hi - lo) / 2^bits`.
#[derive(Debug, Clone, Copy)]
struct Dac {
    bits: u8,
    lo: f64,
    hi: f64,
}

impl Dac {
    fn lsb(&self) -> f64 {
        (self.hi - self.lo) / (1u32 << self.bits) as f64
    }

    fn value(&self, code: u16) -> f64 {
        let code = (code as f64).min(top_code(self.bits));
        self.lo + code * self.lsb()
    }

    /// The nearest code; a non-finite request gives the code nearest `fallback`.
    fn code(&self, value: f64, fallback: f64) -> DacCode {
        let (value, bad) = if value.is_finite() {
            (value, false)
        } else {
            (fallback, true)
        };
        let clamped = bad || value < self.lo || value > self.hi;
        let c = ((value - self.lo) / self.lsb()).round();
        DacCode {
            code: c.clamp(0.0, top_code(self.bits)) as u16,
            clamped,
        }
    }
}

impl Calibration {
    /// Parses a calibration and validates it: either the plain layout (`encoder:`, ... at
    /// the top) or a ROS 2 parameter file whose node entry has it under `hardware:`, as
    /// `params/hardware.yaml` does.
    pub fn from_yaml(text: &str) -> Result<Self, ParamError> {
        let parse = |v: yaml_serde::Value| -> Result<Self, ParamError> {
            yaml_serde::from_value(v).map_err(|e| ParamError::Parse {
                what: "hardware calibration".into(),
                message: e.to_string(),
            })
        };
        let doc: yaml_serde::Value = yaml_serde::from_str(text).map_err(|e| ParamError::Parse {
            what: "hardware calibration".into(),
            message: e.to_string(),
        })?;
        let nested = doc.as_mapping().and_then(|m| {
            m.values().find_map(|node| {
                node.get("ros__parameters")
                    .and_then(|p| p.get("hardware"))
                    .cloned()
            })
        });
        let c = match nested {
            Some(block) => parse(block)?,
            None => parse(doc)?,
        };
        c.validate()?;
        Ok(c)
    }

    /// Checks every value; the error names the key (`hardware.<section>.<field>`) and its
    /// allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let e = &self.encoder;
        check_range(
            "hardware.encoder.counts_per_rev",
            e.counts_per_rev as f64,
            16.0,
            (1u32 << 24) as f64,
            "in [16, 2^24] counts",
        )?;
        if e.direction != 1 && e.direction != -1 {
            return Err(ParamError::OutOfRange {
                key: "hardware.encoder.direction".into(),
                value: e.direction as f64,
                allowed: "+1 or -1",
            });
        }
        // -pi .. 2 pi (and a margin of a turn either side) must fit in an i32 around the offset.
        let reach = 4.0 * e.counts_per_rev as f64;
        let off = e.offset_counts as f64;
        if off - reach < i32::MIN as f64 || off + reach > i32::MAX as f64 {
            return Err(ParamError::Inconsistent {
                key: "hardware.encoder.offset_counts".into(),
                reason: format!(
                    "offset {} +- 4 revolutions of {} counts leaves the i32 encoder range",
                    e.offset_counts, e.counts_per_rev
                ),
            });
        }
        let l = &self.load_cell;
        check_bits("hardware.load_cell.adc_bits", l.adc_bits)?;
        check_range(
            "hardware.load_cell.zero_adc",
            l.zero_adc,
            0.0,
            top_code(l.adc_bits),
            "inside the A/D range [0, 2^adc_bits - 1]",
        )?;
        check_positive("hardware.load_cell.newtons_per_count", l.newtons_per_count)?;
        check_positive("hardware.load_cell.pulley_radius", l.pulley_radius)?;
        for (name, s) in [
            ("pressure_sensor", &self.pressure_sensor),
            ("supply_sensor", &self.supply_sensor),
        ] {
            check_bits(&format!("hardware.{name}.adc_bits"), s.adc_bits)?;
            check_range(
                &format!("hardware.{name}.zero_adc"),
                s.zero_adc,
                0.0,
                top_code(s.adc_bits),
                "inside the A/D range [0, 2^adc_bits - 1]",
            )?;
            check_positive(&format!("hardware.{name}.mpa_per_count"), s.mpa_per_count)?;
        }
        let r = &self.regulator;
        check_bits("hardware.regulator.dac_bits", r.dac_bits)?;
        check_range(
            "hardware.regulator.mpa_at_zero",
            r.mpa_at_zero,
            0.0,
            10.0,
            "in [0, 10] MPa",
        )?;
        check_range(
            "hardware.regulator.mpa_at_full_scale",
            r.mpa_at_full_scale,
            0.0,
            10.0,
            "in [0, 10] MPa",
        )?;
        if r.mpa_at_full_scale <= r.mpa_at_zero {
            return Err(ParamError::Inconsistent {
                key: "hardware.regulator.mpa_at_zero, hardware.regulator.mpa_at_full_scale".into(),
                reason: format!(
                    "mpa_at_zero {} must be below mpa_at_full_scale {}",
                    r.mpa_at_zero, r.mpa_at_full_scale
                ),
            });
        }
        let m = &self.motor;
        check_bits("hardware.motor.dac_bits", m.dac_bits)?;
        check_range(
            "hardware.motor.amps_at_zero",
            m.amps_at_zero,
            -1000.0,
            0.0,
            "in [-1000, 0] A (0 A must be inside the D/A range)",
        )?;
        check_range(
            "hardware.motor.amps_at_full_scale",
            m.amps_at_full_scale,
            0.0,
            1000.0,
            "in [0, 1000] A (0 A must be inside the D/A range)",
        )?;
        if m.amps_at_full_scale <= m.amps_at_zero {
            return Err(ParamError::Inconsistent {
                key: "hardware.motor.amps_at_zero, hardware.motor.amps_at_full_scale".into(),
                reason: "the D/A range must not be empty".into(),
            });
        }
        check_positive("hardware.motor.torque_constant", m.torque_constant)?;
        check_positive("hardware.motor.gear_ratio", m.gear_ratio)?;
        Ok(())
    }

    // --- encoder ------------------------------------------------------------------------

    /// Joint angle [rad] of an encoder count.
    pub fn angle(&self, count: i32) -> f64 {
        let e = &self.encoder;
        e.direction as f64 * (count as i64 - e.offset_counts as i64) as f64 * TAU
            / e.counts_per_rev as f64
    }

    /// The encoder count nearest an angle [rad] (saturating at the i32 range; NaN -> the
    /// offset).
    pub fn count_from_angle(&self, theta: f64) -> i32 {
        let e = &self.encoder;
        let rel = (e.direction as f64 * theta * e.counts_per_rev as f64 / TAU).round();
        let rel = if rel.is_nan() { 0.0 } else { rel };
        (e.offset_counts as f64 + rel).clamp(i32::MIN as f64, i32::MAX as f64) as i32
    }

    /// One encoder count [rad].
    pub fn angle_resolution(&self) -> f64 {
        TAU / self.encoder.counts_per_rev as f64
    }

    // --- load cell ----------------------------------------------------------------------

    /// Wire force [N] of a load-cell reading.
    pub fn force(&self, adc: u16) -> f64 {
        let l = &self.load_cell;
        adc_to_value(adc, l.zero_adc, l.newtons_per_count)
    }

    /// PAM torque at the joint [N m] of a load-cell reading: force * pulley radius.
    pub fn pam_torque(&self, adc: u16) -> f64 {
        self.force(adc) * self.load_cell.pulley_radius
    }

    /// The load-cell reading nearest a force [N], clamped to the A/D range.
    pub fn adc_from_force(&self, newtons: f64) -> u16 {
        let l = &self.load_cell;
        value_to_adc(newtons, l.adc_bits, l.zero_adc, l.newtons_per_count)
    }

    // --- pressure sensors ---------------------------------------------------------------

    /// PAM pressure [MPa] of a pressure-sensor reading.
    pub fn pressure(&self, adc: u16) -> f64 {
        let s = &self.pressure_sensor;
        adc_to_value(adc, s.zero_adc, s.mpa_per_count)
    }

    /// The pressure-sensor reading nearest a PAM pressure [MPa], clamped to the A/D range.
    pub fn adc_from_pressure(&self, mpa: f64) -> u16 {
        let s = &self.pressure_sensor;
        value_to_adc(mpa, s.adc_bits, s.zero_adc, s.mpa_per_count)
    }

    /// Supply pressure [MPa] of a supply-sensor reading.
    pub fn supply_pressure(&self, adc: u16) -> f64 {
        let s = &self.supply_sensor;
        adc_to_value(adc, s.zero_adc, s.mpa_per_count)
    }

    /// The supply-sensor reading nearest a supply pressure [MPa], clamped to the A/D range.
    pub fn adc_from_supply_pressure(&self, mpa: f64) -> u16 {
        let s = &self.supply_sensor;
        value_to_adc(mpa, s.adc_bits, s.zero_adc, s.mpa_per_count)
    }

    // --- regulator ----------------------------------------------------------------------

    fn regulator_channel(&self) -> Dac {
        let r = &self.regulator;
        Dac {
            bits: r.dac_bits,
            lo: r.mpa_at_zero,
            hi: r.mpa_at_full_scale,
        }
    }

    /// The regulator D/A code nearest a pressure [MPa], clamped to the D/A range. A
    /// non-finite request gives the lowest pressure's code, flagged as clamped.
    pub fn regulator_dac(&self, mpa: f64) -> DacCode {
        let ch = self.regulator_channel();
        ch.code(mpa, ch.lo)
    }

    /// The regulator set pressure [MPa] of a D/A code.
    pub fn pressure_from_dac(&self, code: u16) -> f64 {
        self.regulator_channel().value(code)
    }

    /// One regulator D/A step [MPa].
    pub fn regulator_lsb(&self) -> f64 {
        self.regulator_channel().lsb()
    }

    // --- motor --------------------------------------------------------------------------

    fn motor_channel(&self) -> Dac {
        let m = &self.motor;
        Dac {
            bits: m.dac_bits,
            lo: m.amps_at_zero,
            hi: m.amps_at_full_scale,
        }
    }

    /// Joint torque per ampere [N m / A]: gear ratio * torque constant.
    pub fn newton_metres_per_amp(&self) -> f64 {
        self.motor.gear_ratio * self.motor.torque_constant
    }

    /// The motor D/A code nearest a joint torque [N m] (torque -> current through the gear
    /// ratio and torque constant -> code), clamped to the D/A range. A non-finite request
    /// gives the zero-current code, flagged as clamped.
    pub fn motor_dac(&self, torque: f64) -> DacCode {
        self.motor_channel()
            .code(torque / self.newton_metres_per_amp(), 0.0)
    }

    /// The code for zero motor current (mid-scale on a symmetric bipolar range).
    pub fn motor_zero_dac(&self) -> u16 {
        self.motor_dac(0.0).code
    }

    /// The joint torque [N m] of a motor D/A code.
    pub fn torque_from_dac(&self, code: u16) -> f64 {
        self.motor_channel().value(code) * self.newton_metres_per_amp()
    }

    /// One motor D/A step as joint torque [N m].
    pub fn motor_lsb(&self) -> f64 {
        self.motor_channel().lsb() * self.newton_metres_per_amp()
    }
}

fn check_bits(key: &str, bits: u8) -> Result<(), ParamError> {
    check_range(key, bits as f64, 8.0, 16.0, "in [8, 16] bits")
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    #[test]
    fn shipped_yaml_equals_defaults_and_validates() {
        let text = include_str!("../../params/hardware.yaml");
        let c = Calibration::from_yaml(text).unwrap();
        assert_eq!(c, Calibration::default());
        Calibration::default().validate().unwrap();
    }

    #[test]
    fn unknown_key_is_rejected_by_name() {
        let text = include_str!("../../params/hardware.yaml").replace("gear_ratio:", "gear:");
        let err = Calibration::from_yaml(&text).unwrap_err().to_string();
        assert!(err.contains("gear"), "{err}");
    }

    /// Breaks one value of a calibration.
    type Breaker = fn(&mut Calibration);

    #[test]
    fn validation_names_the_dotted_key() {
        let cases: [(Breaker, &str); 8] = [
            (
                |c| c.encoder.counts_per_rev = 0,
                "hardware.encoder.counts_per_rev",
            ),
            (|c| c.encoder.direction = 0, "hardware.encoder.direction"),
            (
                |c| c.encoder.offset_counts = i32::MAX,
                "hardware.encoder.offset_counts",
            ),
            (|c| c.load_cell.adc_bits = 20, "hardware.load_cell.adc_bits"),
            (
                |c| c.pressure_sensor.mpa_per_count = -1.0,
                "hardware.pressure_sensor.mpa_per_count",
            ),
            (
                |c| c.supply_sensor.zero_adc = 70000.0,
                "hardware.supply_sensor.zero_adc",
            ),
            (
                |c| c.regulator.mpa_at_full_scale = 0.0,
                "hardware.regulator.mpa_at_zero, hardware.regulator.mpa_at_full_scale",
            ),
            (
                |c| c.motor.gear_ratio = f64::NAN,
                "hardware.motor.gear_ratio",
            ),
        ];
        for (break_it, key) in cases {
            let mut c = Calibration::default();
            break_it(&mut c);
            let err = c.validate().unwrap_err();
            let got = match &err {
                ParamError::OutOfRange { key, .. } | ParamError::Inconsistent { key, .. } => key,
                other => panic!("{other}"),
            };
            assert_eq!(got, key, "{err}");
        }
    }

    #[test]
    fn joint_range_is_representable() {
        let c = Calibration::default();
        for theta in [-PI, 0.0, 2.0 * PI, 3.0 * PI] {
            let n = c.count_from_angle(theta);
            assert!((c.angle(n) - theta).abs() <= 0.5 * c.angle_resolution());
        }
        let mut flipped = c;
        flipped.encoder.direction = -1;
        flipped.encoder.offset_counts = 1000;
        assert_eq!(flipped.count_from_angle(0.0), 1000);
        assert!(flipped.count_from_angle(1.0) < 1000);
        assert!((flipped.angle(flipped.count_from_angle(1.0)) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn motor_zero_is_mid_scale_and_exact() {
        let c = Calibration::default();
        assert_eq!(c.motor_zero_dac(), 0x8000);
        assert_eq!(c.torque_from_dac(0x8000), 0.0);
        assert_eq!(c.torque_from_dac(0), -300.0);
        assert!((c.torque_from_dac(u16::MAX) - (300.0 - c.motor_lsb())).abs() < 1e-9);
        assert_eq!(c.regulator_dac(0.0).code, 0);
        assert_eq!(c.pressure_from_dac(0), 0.0);
    }

    #[test]
    fn clamping_is_reported() {
        let c = Calibration::default();
        let top = c.regulator_dac(0.6);
        assert_eq!(
            top,
            DacCode {
                code: u16::MAX,
                clamped: false
            }
        );
        assert_eq!(
            c.regulator_dac(0.7),
            DacCode {
                code: u16::MAX,
                clamped: true
            }
        );
        assert_eq!(
            c.regulator_dac(-0.1),
            DacCode {
                code: 0,
                clamped: true
            }
        );
        assert_eq!(
            c.regulator_dac(f64::NAN),
            DacCode {
                code: 0,
                clamped: true
            }
        );
        assert_eq!(
            c.motor_dac(500.0),
            DacCode {
                code: u16::MAX,
                clamped: true
            }
        );
        assert_eq!(
            c.motor_dac(-500.0),
            DacCode {
                code: 0,
                clamped: true
            }
        );
        assert_eq!(
            c.motor_dac(-300.0),
            DacCode {
                code: 0,
                clamped: false
            }
        );
        assert_eq!(
            c.motor_dac(f64::INFINITY),
            DacCode {
                code: 0x8000,
                clamped: true
            }
        );
        assert!(!c.motor_dac(299.99).clamped);
        // A/D inverses clamp to the converter's range.
        assert_eq!(c.adc_from_force(-1e6), 0);
        assert_eq!(c.adc_from_force(1e9), u16::MAX);
        assert_eq!(c.adc_from_pressure(f64::NAN), 0);
    }

    proptest! {
        #[test]
        fn encoder_round_trip(theta in -4.0 * PI..8.0 * PI) {
            let c = Calibration::default();
            prop_assert!((c.angle(c.count_from_angle(theta)) - theta).abs() <= 0.5 * c.angle_resolution() + 1e-12);
        }

        #[test]
        fn encoder_counts_round_trip(n in -100_000i32..100_000, off in -1000i32..1000, neg: bool) {
            let mut c = Calibration::default();
            c.encoder.offset_counts = off;
            c.encoder.direction = if neg { -1 } else { 1 };
            prop_assert_eq!(c.count_from_angle(c.angle(n)), n);
        }

        #[test]
        fn adc_round_trips_within_one_count(adc: u16) {
            let c = Calibration::default();
            prop_assert_eq!(c.adc_from_force(c.force(adc)), adc);
            prop_assert_eq!(c.adc_from_pressure(c.pressure(adc)), adc);
            prop_assert_eq!(c.adc_from_supply_pressure(c.supply_pressure(adc)), adc);
        }

        #[test]
        fn si_round_trips_within_half_a_count(force in 0.0..12_000.0f64, p in 0.0..0.95f64) {
            let c = Calibration::default();
            prop_assert!((c.force(c.adc_from_force(force)) - force).abs() <= 0.5 * c.load_cell.newtons_per_count + 1e-9);
            prop_assert!((c.pressure(c.adc_from_pressure(p)) - p).abs() <= 0.5 * c.pressure_sensor.mpa_per_count + 1e-12);
            let r = c.load_cell.pulley_radius;
            prop_assert!((c.pam_torque(c.adc_from_force(force)) - r * force).abs() <= 0.5 * r * c.load_cell.newtons_per_count + 1e-9);
        }

        #[test]
        fn dac_round_trips_within_one_lsb(p in 0.0..=0.6f64, tau in -300.0..300.0f64) {
            let c = Calibration::default();
            let code = c.regulator_dac(p);
            prop_assert!(!code.clamped);
            prop_assert!((c.pressure_from_dac(code.code) - p).abs() <= c.regulator_lsb());
            let m = c.motor_dac(tau);
            prop_assert!(!m.clamped);
            prop_assert!((c.torque_from_dac(m.code) - tau).abs() <= c.motor_lsb());
        }

        #[test]
        fn dac_codes_round_trip_exactly(code: u16, bits in 8u8..=16) {
            let mut c = Calibration::default();
            c.regulator.dac_bits = bits;
            c.motor.dac_bits = bits;
            let code = code & (((1u32 << bits) - 1) as u16);
            prop_assert_eq!(c.regulator_dac(c.pressure_from_dac(code)).code, code);
            prop_assert_eq!(c.motor_dac(c.torque_from_dac(code)).code, code);
        }
    }
}
