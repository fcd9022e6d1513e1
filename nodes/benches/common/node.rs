//! A node of the suite as the benches start it: on ROS domain `domain`, discovery on
//! loopback only, with `params/pe_arm.yaml` and then `extra` ROS arguments, its output
//! discarded.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

pub fn spawn(exe: &str, domain: u16, extra: &[String]) -> Child {
    let params = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../params/pe_arm.yaml");
    Command::new(exe)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .arg("--ros-args")
        .arg("--params-file")
        .arg(&params)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("node starts")
}
