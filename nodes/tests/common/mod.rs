//! What the DDS end-to-end tests share: the parameter files, and a node's command on a
//! domain of its own, on loopback only.

pub mod suite;

use std::path::PathBuf;
use std::process::Command;

/// `params/FILE` of this repository.
pub fn params(file: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../params")
        .join(file)
        .display()
        .to_string()
}

/// `exe` on ROS domain `domain`, discovery on loopback only, the default service mapping.
pub fn ros_command(exe: &str, domain: u16) -> Command {
    let mut c = Command::new(exe);
    c.env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_LOCALHOST_ONLY", "1")
        .env_remove("RMW_IMPLEMENTATION");
    c
}

/// A participant of the test itself on ROS domain `domain`, discovery on loopback only, the
/// service mapping of `rmw` (`None`: the default). Passed to the node, not set in the
/// environment, which the tests of a binary share across their threads.
#[allow(dead_code)]
pub fn loopback_env(domain: u16, rmw: Option<&str>) -> pe_hybrid_nodes::ros::env::RosEnv {
    pe_hybrid_nodes::ros::env::RosEnv::from_lookup(|k| match k {
        "ROS_DOMAIN_ID" => Some(domain.to_string()),
        "ROS_AUTOMATIC_DISCOVERY_RANGE" => Some("LOCALHOST".into()),
        "RMW_IMPLEMENTATION" => rmw.map(str::to_string),
        _ => None,
    })
    .expect("a valid test environment")
}
