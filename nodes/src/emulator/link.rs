//! Fault injection on the emulator's network link, without sockets: what happens to each
//! sensor packet on its way out (stall, wrong version, corruption, loss, duplication,
//! reordering, jitter) and whether an incoming datagram is lost. Seeded, so a run repeats.

use super::rng::Rng;
use pe_hybrid::hardware::protocol::reseal;
use pe_hybrid::hardware::{SensorPacket, PROTOCOL_VERSION, SENSOR_PACKET_LEN};
use serde::Serialize;

/// Which direction `--loss` drops packets in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LossDirection {
    /// Sensor packets out and command packets in.
    #[default]
    Both,
    /// Sensor packets only.
    Outgoing,
    /// Command packets only.
    Incoming,
}

/// The link's impairments (all off by default).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkConfig {
    /// Probability of dropping a packet.
    pub loss: f64,
    pub loss_direction: LossDirection,
    /// Each sensor datagram is delayed by a uniform 0 ..= `jitter_us` [us].
    pub jitter_us: u64,
    /// Probability of sending a sensor packet twice.
    pub duplicate: f64,
    /// Probability of holding a sensor packet back and sending it after the next one.
    pub reorder: f64,
    /// Probability of flipping one byte of a sensor packet (its CRC then fails).
    pub corrupt: f64,
    /// The board stops sending for `stall_us` every `stall_every_us` [us] of run time.
    pub stall_every_us: Option<u64>,
    pub stall_us: u64,
    /// From this run time [us] on, for `bad_version_for_us`, packets carry the wrong
    /// protocol version (with a valid CRC).
    pub bad_version_at_us: Option<u64>,
    pub bad_version_for_us: u64,
    pub seed: u64,
}

impl LinkConfig {
    /// Checks the probabilities; the key is the flag's name.
    pub fn validate(&self) -> Result<(), pe_hybrid::model::ParamError> {
        use pe_hybrid::model::params::check_range;
        for (key, p) in [
            ("loss", self.loss),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
            ("corrupt", self.corrupt),
        ] {
            check_range(key, p, 0.0, 1.0, "a probability in [0, 1]")?;
        }
        Ok(())
    }
}

/// One datagram to send after `delay_us`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Datagram {
    pub bytes: [u8; SENSOR_PACKET_LEN],
    pub delay_us: u64,
    /// The sensor sequence it carries.
    pub sequence: u32,
    /// It will decode at the host (not corrupted, right version).
    pub valid: bool,
}

/// What the link did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct LinkCounters {
    pub dropped_out: u64,
    pub dropped_in: u64,
    pub corrupted: u64,
    pub duplicated: u64,
    pub reordered: u64,
    pub bad_version: u64,
    pub stalled_periods: u64,
}

/// The impaired link.
#[derive(Debug, Clone)]
pub struct Link {
    cfg: LinkConfig,
    rng: Rng,
    /// A packet held back by reordering, with its copy count.
    held: Option<(Datagram, u8)>,
    counters: LinkCounters,
}

impl Link {
    pub fn new(cfg: &LinkConfig) -> Self {
        Self {
            cfg: *cfg,
            rng: Rng::new(cfg.seed ^ 0x6C69_6E6B), // "link": a stream apart from the A/D noise
            held: None,
            counters: LinkCounters::default(),
        }
    }

    /// The board is stalled at this run time (it builds and sends no sensor packet).
    pub fn stalled(&self, run_time_us: u64) -> bool {
        match self.cfg.stall_every_us {
            Some(every) if every > 0 && run_time_us >= every => {
                run_time_us % every < self.cfg.stall_us
            }
            _ => false,
        }
    }

    /// Counts a period in which the board was stalled.
    pub fn note_stall(&mut self) {
        self.counters.stalled_periods += 1;
    }

    /// The datagrams a sensor packet becomes, appended to `out` (0 to 4 of them: dropped,
    /// held back, duplicated, or released together with a held one).
    pub fn outgoing(&mut self, packet: &SensorPacket, run_time_us: u64, out: &mut Vec<Datagram>) {
        let mut bytes = packet.encode();
        let mut valid = true;
        if let Some(at) = self.cfg.bad_version_at_us {
            if run_time_us >= at && run_time_us - at < self.cfg.bad_version_for_us {
                bytes[4..6].copy_from_slice(&PROTOCOL_VERSION.wrapping_add(1).to_le_bytes());
                reseal(&mut bytes);
                valid = false;
                self.counters.bad_version += 1;
            }
        }
        if self.rng.chance(self.cfg.corrupt) {
            let at = self.rng.below(SENSOR_PACKET_LEN as u64) as usize;
            bytes[at] ^= 1 + self.rng.below(255) as u8;
            valid = false;
            self.counters.corrupted += 1;
        }
        if self.cfg.loss_direction != LossDirection::Incoming && self.rng.chance(self.cfg.loss) {
            self.counters.dropped_out += 1;
            self.release_held(out);
            return;
        }
        let copies = if self.rng.chance(self.cfg.duplicate) {
            self.counters.duplicated += 1;
            2
        } else {
            1
        };
        let datagram = Datagram {
            bytes,
            delay_us: 0,
            sequence: packet.sequence,
            valid,
        };
        if self.held.is_none() && self.rng.chance(self.cfg.reorder) {
            self.counters.reordered += 1;
            self.held = Some((datagram, copies));
            return;
        }
        self.push(datagram, copies, out);
        self.release_held(out);
    }

    /// Sends a held-back packet now (after the one just sent, or at the end of a run).
    pub fn release_held(&mut self, out: &mut Vec<Datagram>) {
        if let Some((d, copies)) = self.held.take() {
            self.push(d, copies, out);
        }
    }

    fn push(&mut self, d: Datagram, copies: u8, out: &mut Vec<Datagram>) {
        for _ in 0..copies {
            let delay_us = if self.cfg.jitter_us > 0 {
                self.rng.below(self.cfg.jitter_us + 1)
            } else {
                0
            };
            out.push(Datagram { delay_us, ..d });
        }
    }

    /// Whether an incoming datagram is lost.
    pub fn drop_incoming(&mut self) -> bool {
        let lost =
            self.cfg.loss_direction != LossDirection::Outgoing && self.rng.chance(self.cfg.loss);
        if lost {
            self.counters.dropped_in += 1;
        }
        lost
    }

    pub fn counters(&self) -> &LinkCounters {
        &self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pe_hybrid::hardware::DecodeError;

    fn packet(sequence: u32) -> SensorPacket {
        SensorPacket {
            sequence,
            ..Default::default()
        }
    }

    fn run(cfg: LinkConfig, n: u32) -> (Vec<Datagram>, LinkCounters) {
        let mut link = Link::new(&cfg);
        let mut out = Vec::new();
        for k in 0..n {
            link.outgoing(&packet(k), k as u64 * 4000, &mut out);
        }
        link.release_held(&mut out);
        (out, *link.counters())
    }

    #[test]
    fn clean_link_passes_everything_in_order() {
        let (out, c) = run(LinkConfig::default(), 100);
        assert_eq!(out.len(), 100);
        assert!(out.iter().enumerate().all(|(k, d)| d.sequence == k as u32
            && d.valid
            && d.delay_us == 0
            && SensorPacket::decode(&d.bytes) == Ok(packet(k as u32))));
        assert_eq!(c, LinkCounters::default());
    }

    #[test]
    fn loss_duplicate_and_corruption_rates() {
        let n = 20_000;
        let cfg = LinkConfig {
            loss: 0.1,
            duplicate: 0.05,
            corrupt: 0.02,
            seed: 3,
            ..Default::default()
        };
        let (out, c) = run(cfg, n);
        let rate = |x: u64| x as f64 / n as f64;
        assert!((rate(c.dropped_out) - 0.1).abs() < 0.01, "{c:?}");
        assert!((rate(c.duplicated) - 0.045).abs() < 0.01, "{c:?}");
        assert!((rate(c.corrupted) - 0.02).abs() < 0.005, "{c:?}");
        for d in &out {
            let decoded = SensorPacket::decode(&d.bytes);
            assert_eq!(d.valid, decoded.is_ok());
            if !d.valid {
                assert!(matches!(decoded, Err(DecodeError::BadCrc { .. })));
            }
        }
        // Same seed, same run.
        assert_eq!(run(cfg, n).0, out);
    }

    #[test]
    fn reorder_swaps_consecutive_packets() {
        let cfg = LinkConfig {
            reorder: 1.0,
            ..Default::default()
        };
        let (out, c) = run(cfg, 4);
        let seqs: Vec<u32> = out.iter().map(|d| d.sequence).collect();
        assert_eq!(seqs, [1, 0, 3, 2]);
        assert_eq!(c.reordered, 2);
    }

    #[test]
    fn jitter_stays_in_range() {
        let cfg = LinkConfig {
            jitter_us: 3000,
            ..Default::default()
        };
        let (out, _) = run(cfg, 2000);
        assert!(out.iter().all(|d| d.delay_us <= 3000));
        assert!(out.iter().any(|d| d.delay_us > 2500) && out.iter().any(|d| d.delay_us < 500));
    }

    #[test]
    fn bad_version_window() {
        let cfg = LinkConfig {
            bad_version_at_us: Some(8000),
            bad_version_for_us: 8000,
            ..Default::default()
        };
        let (out, c) = run(cfg, 6);
        let valid: Vec<bool> = out.iter().map(|d| d.valid).collect();
        assert_eq!(valid, [true, true, false, false, true, true]);
        assert_eq!(c.bad_version, 2);
        assert_eq!(
            SensorPacket::decode(&out[2].bytes),
            Err(DecodeError::BadVersion {
                got: 2,
                expected: 1
            })
        );
    }

    #[test]
    fn stalls_every_period() {
        let link = Link::new(&LinkConfig {
            stall_every_us: Some(1_000_000),
            stall_us: 20_000,
            ..Default::default()
        });
        assert!(!link.stalled(0) && !link.stalled(10_000));
        assert!(link.stalled(1_000_000) && link.stalled(1_016_000));
        assert!(!link.stalled(1_020_000));
        assert!(link.stalled(2_004_000));
    }

    #[test]
    fn incoming_loss_respects_direction() {
        let mut out_only = Link::new(&LinkConfig {
            loss: 1.0,
            loss_direction: LossDirection::Outgoing,
            ..Default::default()
        });
        assert!(!out_only.drop_incoming());
        let mut in_only = Link::new(&LinkConfig {
            loss: 1.0,
            loss_direction: LossDirection::Incoming,
            ..Default::default()
        });
        assert!(in_only.drop_incoming());
        let mut v = Vec::new();
        in_only.outgoing(&packet(0), 0, &mut v);
        assert_eq!(v.len(), 1);
    }
}
