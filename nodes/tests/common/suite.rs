//! The node suite started as processes, and `pe_request` run against it: shared by the
//! DDS tests that start the four nodes.
#![allow(dead_code)]

use super::{params, ros_command as command};
use serde_json::Value;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// The four nodes, killed when dropped.
pub struct Suite {
    domain: u16,
    lockstep: bool,
    children: Vec<(String, Child)>,
    /// Where each node's stdout and stderr go (`NAME.log`); `None`: nowhere.
    log_dir: Option<std::path::PathBuf>,
}

impl Suite {
    pub fn exe(name: &str) -> &'static str {
        match name {
            "planner" => env!("CARGO_BIN_EXE_planner"),
            "plant_bridge" => env!("CARGO_BIN_EXE_plant_bridge"),
            "pam_converter" => env!("CARGO_BIN_EXE_pam_converter"),
            "motor_stabilizer" => env!("CARGO_BIN_EXE_motor_stabilizer"),
            "recorder" => env!("CARGO_BIN_EXE_recorder"),
            other => panic!("no node {other}"),
        }
    }

    pub fn start(domain: u16, lockstep: bool, nodes: &[&str]) -> Self {
        let mut s = Suite {
            domain,
            lockstep,
            children: vec![],
            log_dir: None,
        };
        for n in nodes {
            s.spawn(n);
        }
        s
    }

    /// The suite with each node's output in `dir/NAME.log`.
    pub fn start_logged(domain: u16, lockstep: bool, dir: &std::path::Path) -> Self {
        let mut s = Self::start(domain, lockstep, &[]);
        s.log_dir = Some(dir.to_path_buf());
        s
    }

    pub fn spawn(&mut self, name: &str) {
        self.spawn_with(name, &[]);
    }

    /// Starts node `name` with `-p` overrides (`key:=value`).
    pub fn spawn_with(&mut self, name: &str, overrides: &[String]) {
        let mut c = command(Self::exe(name), self.domain);
        c.arg("--ros-args")
            .arg("--params-file")
            .arg(params("pe_arm.yaml"));
        if self.lockstep {
            c.arg("--params-file").arg(params("pe_arm_lockstep.yaml"));
        }
        for o in overrides {
            c.arg("-p").arg(o);
        }
        let (out, err) = match &self.log_dir {
            Some(dir) => {
                let f = std::fs::File::create(dir.join(format!("{name}.log"))).unwrap();
                (Stdio::from(f.try_clone().unwrap()), Stdio::from(f))
            }
            None => (Stdio::null(), Stdio::null()),
        };
        let child = c.stdout(out).stderr(err).spawn().expect("node starts");
        self.children.push((name.to_string(), child));
    }

    /// Node `name`'s process, no longer stopped when the suite is dropped.
    pub fn take(&mut self, name: &str) -> Child {
        let i = self
            .children
            .iter()
            .position(|(n, _)| n == name)
            .expect("running");
        self.children.remove(i).1
    }

    pub fn kill(&mut self, name: &str) {
        let mut child = self.take(name);
        child.kill().unwrap();
        child.wait().unwrap();
    }
}

impl Suite {
    /// Stops node `name` as Ctrl-C does (it finishes what it writes), and waits for it.
    pub fn interrupt(&mut self, name: &str) {
        let mut child = self.take(name);
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        let deadline = Instant::now() + Duration::from_secs(20);
        while child.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "{name} did not stop on SIGINT");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Suite {
    fn drop(&mut self) {
        for (_, c) in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs pe_request and parses its JSON line.
pub fn request(domain: u16, args: &[&str]) -> Value {
    let out = command(env!("CARGO_BIN_EXE_pe_request"), domain)
        .args(args)
        .args(["--json", "--timeout", "90"])
        .output()
        .expect("pe_request runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_else(|| {
        panic!(
            "pe_request {args:?} printed nothing; stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"))
}
