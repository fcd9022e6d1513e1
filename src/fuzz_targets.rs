//! Entry points for the coverage-guided fuzzers in `fuzz/` and for the replay of their
//! corpora in `tests/fuzz_corpus.rs`: each feeds arbitrary bytes to one parser of this crate.
//! A parser may refuse any input (with an error that says why); it must never panic, and
//! what it accepts must be what it promises. Each target checks that promise with an
//! assertion, so a fuzzer finds a broken one as it finds a panic.

use crate::hardware::frontend::BoardFrontEnd;
use crate::hardware::protocol::{CommandPacket, SensorPacket};
use crate::hardware::velocity::DEFAULT_CUTOFF_HZ;
use crate::hardware::Calibration;
use crate::model::ModelParams;
use crate::preset::Preset;

/// The datagrams in `data`: each a length byte, then that many bytes (fewer at the end).
fn datagrams(mut data: &[u8]) -> impl Iterator<Item = &[u8]> {
    std::iter::from_fn(move || {
        let (&n, rest) = data.split_first()?;
        let (packet, rest) = rest.split_at((n as usize).min(rest.len()));
        data = rest;
        Some(packet)
    })
}

/// The board protocol (`hardware::protocol`) and the host's end of the link
/// (`hardware::frontend`), fed a sequence of datagrams. A packet that decodes encodes back
/// to the same bytes, and every sample the front end accepts is finite.
pub fn board_packets(data: &[u8]) {
    let mut front = BoardFrontEnd::new(
        &Calibration::default(),
        &ModelParams::default(),
        DEFAULT_CUTOFF_HZ,
    );
    for packet in datagrams(data) {
        if let Ok(p) = SensorPacket::decode(packet) {
            assert_eq!(&p.encode()[..], packet, "a sensor packet re-encodes");
        }
        if let Ok(p) = CommandPacket::decode(packet) {
            assert_eq!(&p.encode()[..], packet, "a command packet re-encodes");
        }
        if let Ok(s) = front.accept(packet) {
            let m = s.measurement;
            for (name, v) in [
                ("time", m.time),
                ("theta", m.theta),
                ("theta_dot", m.theta_dot),
                ("pressure", m.pressure),
                ("force", m.force),
                ("pam_torque", m.pam_torque),
                ("supply_pressure", s.supply_pressure),
            ] {
                assert!(v.is_finite(), "an accepted sample has {name} = {v}");
            }
        }
    }
}

/// The model file (`params/model.yaml`'s keys), a preset and a board calibration: what each
/// accepts has passed its own validation.
pub fn model_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(m) = ModelParams::from_yaml(text) {
        m.validate().expect("an accepted model validates");
    }
    if let Ok(p) = Preset::from_yaml(text) {
        p.validate().expect("an accepted preset validates");
    }
    if let Ok(c) = Calibration::from_yaml(text) {
        c.validate().expect("an accepted calibration validates");
    }
}
