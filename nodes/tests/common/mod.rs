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
