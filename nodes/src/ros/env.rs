//! The ROS 2 environment conventions ros2-client does not read itself: `ROS_DOMAIN_ID`,
//! `ROS_LOCALHOST_ONLY` / `ROS_AUTOMATIC_DISCOVERY_RANGE`, and `RMW_IMPLEMENTATION` (which
//! picks the service mapping), and `PE_HYBRID_DDS_INTERFACES` (which interfaces DDS uses).

use ros2_client::ServiceMapping;

/// What the environment asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RosEnv {
    pub domain_id: u16,
    /// Discover and announce on 127.0.0.1 only.
    pub localhost_only: bool,
    /// Cyclone (`rmw_cyclonedds_cpp`) or Enhanced (`rmw_fastrtps_cpp`, the default).
    pub cyclone_services: bool,
    /// `PE_HYBRID_DDS_INTERFACES`: the addresses of the interfaces DDS may use (comma
    /// separated), for a host with several networks; empty means every interface. Ignored
    /// when discovery is limited to localhost.
    pub interfaces: Vec<std::net::IpAddr>,
}

/// The variable that names the interfaces DDS may use, by address.
pub const INTERFACES_VAR: &str = "PE_HYBRID_DDS_INTERFACES";

/// A malformed environment variable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("environment variable {var}={value}: {reason}")]
pub struct EnvError {
    pub var: &'static str,
    pub value: String,
    pub reason: &'static str,
}

impl RosEnv {
    /// Reads the process environment.
    pub fn from_env() -> Result<Self, EnvError> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// Reads through `get` (for tests).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Self, EnvError> {
        let domain_id = match get("ROS_DOMAIN_ID").filter(|v| !v.trim().is_empty()) {
            None => 0,
            Some(v) => match v.trim().parse::<u16>() {
                Ok(d) if d <= 232 => d,
                _ => {
                    return Err(EnvError {
                        var: "ROS_DOMAIN_ID",
                        value: v,
                        reason: "must be an integer in 0..=232",
                    })
                }
            },
        };
        let range = get("ROS_AUTOMATIC_DISCOVERY_RANGE").map(|v| v.trim().to_uppercase());
        let localhost_only = match range.as_deref() {
            Some("LOCALHOST") | Some("OFF") => true,
            Some("SUBNET") | Some("SYSTEM_DEFAULT") => false,
            Some("") | None => get("ROS_LOCALHOST_ONLY").is_some_and(|v| v.trim() == "1"),
            Some(_) => {
                return Err(EnvError {
                    var: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                    value: range.unwrap_or_default(),
                    reason: "must be LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT",
                })
            }
        };
        let cyclone_services =
            get("RMW_IMPLEMENTATION").is_some_and(|v| v.trim() == "rmw_cyclonedds_cpp");
        let mut interfaces = Vec::new();
        for a in get(INTERFACES_VAR)
            .unwrap_or_default()
            .split(',')
            .map(str::trim)
            .filter(|a| !a.is_empty())
        {
            interfaces.push(a.parse().map_err(|_| EnvError {
                var: INTERFACES_VAR,
                value: a.to_string(),
                reason: "each comma-separated entry must be an IP address of this host",
            })?);
        }
        Ok(Self {
            domain_id,
            localhost_only,
            cyclone_services,
            interfaces,
        })
    }

    /// The service mapping matching the RMW the peers use.
    pub fn service_mapping(&self) -> ServiceMapping {
        if self.cyclone_services {
            ServiceMapping::Cyclone
        } else {
            ServiceMapping::Enhanced
        }
    }

    /// A DDS context honouring the domain and the discovery range.
    pub fn context(&self) -> Result<ros2_client::Context, String> {
        use ros2_client::dds::rustdds::DomainParticipantBuilder;
        let mut b = DomainParticipantBuilder::new(self.domain_id);
        if self.localhost_only {
            b = b.with_only_networks([std::net::Ipv4Addr::LOCALHOST]);
        } else if !self.interfaces.is_empty() {
            b = b.with_only_networks(self.interfaces.iter().copied());
        }
        let dp = b
            .build()
            .map_err(|e| format!("cannot create the DDS participant: {e:?}"))?;
        ros2_client::Context::from_domain_participant(dp)
            .map_err(|e| format!("cannot create the ROS 2 context: {e:?}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> Result<RosEnv, EnvError> {
        let pairs: Vec<(String, String)> = pairs
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        RosEnv::from_lookup(|k| pairs.iter().find(|(a, _)| a == k).map(|(_, b)| b.clone()))
    }

    #[test]
    fn conventions() {
        let d = env(&[]).unwrap();
        assert_eq!(
            (d.domain_id, d.localhost_only, d.cyclone_services),
            (0, false, false)
        );
        assert_eq!(env(&[("ROS_DOMAIN_ID", "42")]).unwrap().domain_id, 42);
        assert!(env(&[("ROS_DOMAIN_ID", "300")])
            .unwrap_err()
            .to_string()
            .contains("ROS_DOMAIN_ID"));
        assert!(env(&[("ROS_LOCALHOST_ONLY", "1")]).unwrap().localhost_only);
        assert!(
            env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")])
                .unwrap()
                .localhost_only
        );
        assert!(
            !env(&[
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
                ("ROS_LOCALHOST_ONLY", "1")
            ])
            .unwrap()
            .localhost_only
        );
        assert!(env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "moon")]).is_err());
        assert_eq!(
            env(&[(INTERFACES_VAR, "192.0.2.2, 10.1.2.3")])
                .unwrap()
                .interfaces
                .len(),
            2
        );
        let bad = env(&[(INTERFACES_VAR, "192.0.2.2,eth0")]).unwrap_err();
        assert_eq!((bad.var, bad.value.as_str()), (INTERFACES_VAR, "eth0"));
        assert_eq!(
            env(&[("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")])
                .unwrap()
                .service_mapping(),
            ServiceMapping::Cyclone
        );
        assert_eq!(
            env(&[("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")])
                .unwrap()
                .service_mapping(),
            ServiceMapping::Enhanced
        );
    }
}
