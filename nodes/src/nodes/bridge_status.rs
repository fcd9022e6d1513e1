//! What the planner and the controllers know of the plant bridge beyond the joint states:
//! whether it applies the controllers' commands, read from its `/diagnostics` (key `mode`).
//! Joint states keep coming while the bridge is inactive or a fault is latched, so without
//! this a goal would run to its end on an arm that nobody drives and report success, and a
//! controller would go on following a plan that the bridge, activated again, would apply
//! from wherever the arm has gone meanwhile.

use crate::ros::params::NodeParams;
use crate::ros::{qos, RosNode};
use pe_hybrid_msgs::DiagnosticArray;
use ros2_client::Subscription;

/// The subscription to `/diagnostics` that carries the bridge's status, and the bridge's
/// fully qualified node name in `rn`'s namespace (for [`BridgeStatus::from_diagnostics`]).
pub fn subscribe<P: NodeParams>(
    rn: &mut RosNode<P>,
) -> Result<(Subscription<DiagnosticArray>, String), String> {
    let sub = rn.subscription::<DiagnosticArray>("/diagnostics", qos::reliable(100))?;
    let bridge = rn
        .names
        .resolve("plant_bridge")
        .map_err(|e| e.to_string())?;
    Ok((sub, bridge))
}

/// The bridge's latest status.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeStatus {
    /// `inactive`, `awaiting`, `running`, `stale` or `latched` (the guard's mode).
    pub mode: String,
    /// Its diagnostic message (what is latched, and why).
    pub message: String,
}

impl BridgeStatus {
    /// The status of the bridge named `bridge` (its fully qualified node name) in `array`.
    pub fn from_diagnostics(array: &DiagnosticArray, bridge: &str) -> Option<Self> {
        let s = array.status.iter().find(|s| s.name == bridge)?;
        let mode = s.values.iter().find(|kv| kv.key == "mode")?;
        Some(Self {
            mode: mode.value.clone(),
            message: s.message.clone(),
        })
    }

    /// Whether the bridge applies (or awaits) the controllers' commands.
    pub fn applies_commands(&self) -> bool {
        matches!(self.mode.as_str(), "awaiting" | "running" | "stale")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pe_hybrid_msgs::{DiagnosticStatus, KeyValue};

    fn array(name: &str, mode: Option<&str>, message: &str) -> DiagnosticArray {
        DiagnosticArray {
            header: pe_hybrid_msgs::Header::at(ros2_client::builtin_interfaces::Time::from_nanos(
                0,
            )),
            status: vec![DiagnosticStatus {
                level: 0,
                name: name.into(),
                message: message.into(),
                hardware_id: String::new(),
                values: mode
                    .map(|m| KeyValue {
                        key: "mode".into(),
                        value: m.into(),
                    })
                    .into_iter()
                    .collect(),
            }],
        }
    }

    #[test]
    fn the_bridges_mode_is_read_from_its_own_status_only() {
        let b = "/pe_arm/plant_bridge";
        let s = BridgeStatus::from_diagnostics(&array(b, Some("latched"), "fault latched: x"), b)
            .unwrap();
        assert!(!s.applies_commands() && s.message.contains("fault"));
        assert!(
            BridgeStatus::from_diagnostics(&array(b, Some("running"), "running"), b)
                .unwrap()
                .applies_commands()
        );
        assert!(
            BridgeStatus::from_diagnostics(&array("/pe_arm/planner", Some("latched"), ""), b)
                .is_none()
        );
        assert!(BridgeStatus::from_diagnostics(&array(b, None, "ready"), b).is_none());
    }
}
