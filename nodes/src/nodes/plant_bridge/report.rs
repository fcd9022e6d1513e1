//! What the bridge says: `/diagnostics` when the guard's status changes (and once a second),
//! a log line for a refusal or a link error the first time and then every 1000th, the link's
//! counters as JSON.

use crate::plant_link::Sample;
use crate::ros::diagnostics::Diagnostics;
use crate::ros::runtime::Logger;
use pe_hybrid::hardware::frontend::LinkCounters;
use pe_hybrid::safety::guard::Counters;
use pe_hybrid::safety::status::Level;
use pe_hybrid::safety::{GuardStatus, Mode, Refusal};
use std::time::{Duration, Instant};

/// After activation, commands that come from one controller before the other are the
/// controllers starting, not a fault: logged at INFO for this long [s of plant time] (the
/// diagnostics say WARN as always).
const START_GRACE: f64 = 2.0;

pub struct Reporter {
    diag: Diagnostics,
    log: Logger,
    /// Plant time the guard began awaiting its first commands (activation), until it runs.
    awaiting_since: Option<f64>,
    last: Option<GuardStatus>,
    last_sent: Instant,
    refusals: u64,
    last_refusal: String,
    time: f64,
}

fn level(l: Level) -> u8 {
    l as u8
}

/// Few lines for many repeats: the 1st to 5th, then every 1000th.
fn worth_a_line(n: u64) -> bool {
    n <= 5 || n.is_multiple_of(1000)
}

impl Reporter {
    pub fn new(diag: Diagnostics, log: Logger) -> Self {
        Self {
            diag,
            log,
            awaiting_since: None,
            last: None,
            last_sent: Instant::now(),
            refusals: 0,
            last_refusal: String::new(),
            time: 0.0,
        }
    }

    /// The guard's status after deciding for `sample`: reported when it changed, or a
    /// second after the last report.
    pub fn status(
        &mut self,
        s: &GuardStatus,
        sample: &Sample,
        counters: Counters,
        link: Option<LinkCounters>,
        lockstep_timeouts: u64,
    ) {
        self.time = sample.measurement.time;
        match s.mode {
            Mode::Awaiting => {
                self.awaiting_since.get_or_insert(self.time);
            }
            Mode::Stale { .. } => {
                // Still stale when the grace is over: a controller that did not start.
                if self
                    .awaiting_since
                    .is_some_and(|t| self.time - t >= START_GRACE)
                {
                    self.awaiting_since = None;
                    self.log.warn(&s.to_string());
                }
            }
            _ => self.awaiting_since = None,
        }
        let changed = self.last != Some(*s);
        if !changed && self.last_sent.elapsed() < Duration::from_secs(1) {
            return;
        }
        let starting = matches!(s.mode, Mode::Stale { .. })
            && self
                .awaiting_since
                .is_some_and(|t| self.time - t < START_GRACE);
        if changed && starting {
            self.log
                .info(&format!("{s} (the controllers are starting)"));
        } else if changed && s.level() >= Level::Warn {
            self.log.warn(&s.to_string());
        } else if changed && self.last.is_some_and(|l| l.level() >= Level::Warn) {
            self.log.info(&s.to_string());
        }
        let mut values = vec![
            ("mode", s.mode.name().to_string()),
            ("time", format!("{:.3}", sample.measurement.time)),
            ("theta", format!("{:.4}", sample.measurement.theta)),
            ("theta_dot", format!("{:.4}", sample.measurement.theta_dot)),
            ("rejected_commands", counters.refused.to_string()),
            ("last_rejected", self.last_refusal.clone()),
            ("limited_steps", counters.limited_steps.to_string()),
            ("faults_latched", counters.faults_latched.to_string()),
            ("lockstep_timeouts", lockstep_timeouts.to_string()),
        ];
        if let Some(c) = link {
            values.extend([
                ("link_accepted", c.accepted.to_string()),
                ("link_lost", c.lost.to_string()),
                ("link_malformed", c.malformed.to_string()),
                ("link_bad_crc", c.bad_crc.to_string()),
                ("link_bad_version", c.bad_version.to_string()),
                ("link_duplicates", c.duplicates.to_string()),
                ("link_out_of_order", c.out_of_order.to_string()),
                ("link_reboots", c.reboots.to_string()),
                ("link_foreign", c.foreign.to_string()),
                ("link_commands_rejected", c.commands_rejected.to_string()),
            ]);
        }
        self.diag
            .report(level(s.level()), &s.to_string(), &values, self.time);
        self.last = Some(*s);
        self.last_sent = Instant::now();
    }

    /// A status outside a step (a timeout found by the watchdog).
    pub fn status_now(&mut self, s: &GuardStatus, counters: Counters, link: Option<LinkCounters>) {
        let sample = Sample {
            measurement: pe_hybrid::plant::Measurement {
                time: self.time,
                ..Default::default()
            },
            snapshot: Default::default(),
        };
        self.status(s, &sample, counters, link, 0);
    }

    pub fn refused(&mut self, r: &Refusal) {
        self.refusals += 1;
        self.last_refusal = r.to_string();
        if worth_a_line(self.refusals) {
            self.log.warn(&format!(
                "rejected {r}; not applied ({} so far)",
                self.refusals
            ));
        }
    }

    pub fn link_error(&mut self, e: &str, n: u64) {
        if worth_a_line(n) {
            self.log.warn(&format!("plant link: {e} ({n} so far)"));
        }
    }

    pub fn publish_failure(&mut self, what: &str, n: u64) {
        if worth_a_line(n) {
            self.log.warn(&format!(
                "could not publish the {what}; {n} failures so far"
            ));
        }
    }
}

/// The link's counters as JSON.
pub fn link_json(c: &LinkCounters) -> serde_json::Value {
    serde_json::json!({
        "accepted": c.accepted,
        "lost": c.lost,
        "malformed": c.malformed,
        "bad_crc": c.bad_crc,
        "bad_version": c.bad_version,
        "duplicates": c.duplicates,
        "out_of_order": c.out_of_order,
        "reboots": c.reboots,
        "foreign": c.foreign,
        "commands_sent": c.commands_sent,
        "commands_rejected": c.commands_rejected,
    })
}
