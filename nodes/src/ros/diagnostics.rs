//! `/diagnostics` (diagnostic_msgs/DiagnosticArray) from a node: published when the level or
//! message changes and at least once a second otherwise.

use super::time::to_time;
use pe_hybrid_msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue};
use ros2_client::Publisher;
use std::time::{Duration, Instant};

/// A node's diagnostic status.
pub struct Diagnostics {
    publisher: Publisher<DiagnosticArray>,
    name: String,
    last: Option<(u8, String)>,
    last_sent: Option<Instant>,
}

impl Diagnostics {
    pub fn new(publisher: Publisher<DiagnosticArray>, name: &str) -> Self {
        Self {
            publisher,
            name: name.to_string(),
            last: None,
            last_sent: None,
        }
    }

    /// Whether a report of this status would be sent now (it changed, or a second passed);
    /// lets a hot loop skip formatting the values.
    pub fn wants(&self, level: u8, message: &str) -> bool {
        let changed = self
            .last
            .as_ref()
            .is_none_or(|(l, m)| *l != level || m != message);
        changed
            || self
                .last_sent
                .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
    }

    /// Reports the status; sends it if it changed or a second has passed.
    pub fn report(&mut self, level: u8, message: &str, values: &[(&str, String)], stamp: f64) {
        if !self.wants(level, message) {
            return;
        }
        let msg = DiagnosticArray {
            header: Header::at(to_time(stamp)),
            status: vec![DiagnosticStatus {
                level,
                name: self.name.clone(),
                message: message.to_string(),
                hardware_id: "pe_arm".into(),
                values: values
                    .iter()
                    .map(|(k, v)| KeyValue {
                        key: k.to_string(),
                        value: v.clone(),
                    })
                    .collect(),
            }],
        };
        // Diagnostics must never stall a control loop: a full queue drops this report.
        let _ = self.publisher.publish(msg);
        self.last = Some((level, message.to_string()));
        self.last_sent = Some(Instant::now());
    }
}
