//! The plant bridge's parameters: which plant, the loop's timing, the safety layer, the
//! hardware link and its calibration, the real-time options, the simulation and the model.

use crate::ros::params::NodeParams;
use crate::ros::realtime::RealtimeParams;
use pe_hybrid::hardware::Calibration;
use pe_hybrid::model::ModelParams;
use pe_hybrid::plant::SimConfig;
use pe_hybrid::safety::SafetyConfig;
use serde::{Deserialize, Serialize};

/// Which plant the bridge drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantMode {
    /// The simulated arm, in this process.
    Sim,
    /// The real arm's I/O board over UDP (or `pe_board_emulator`).
    Hardware,
}

/// The link to the I/O board (`mode: hardware`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoardParams {
    /// The board's address, HOST:PORT.
    pub address: String,
    /// The local address to bind, HOST:PORT (port 0: any).
    pub bind: String,
    /// The encoder velocity estimate's low-pass cutoff [Hz].
    pub velocity_cutoff: f64,
}

impl Default for BoardParams {
    fn default() -> Self {
        Self {
            address: "127.0.0.1:7300".into(),
            bind: "127.0.0.1:0".into(),
            velocity_cutoff: 40.0,
        }
    }
}

/// The bridge's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantBridgeParams {
    /// `sim` (the simulated arm) or `hardware` (the I/O board over UDP).
    pub mode: PlantMode,
    /// Control rate [Hz]; must be 1 / `model.dt`.
    pub rate: f64,
    /// Simulation: advance only when the step's commands have arrived. With `mode: hardware`
    /// the board clocks the loop (run pe_board_emulator with `--lockstep` for the same).
    pub lockstep: bool,
    /// In lockstep, the longest wait for a step's commands (wall time) [s].
    pub lockstep_timeout: f64,
    /// A command older than this many periods is stale: that actuator goes safe.
    pub command_timeout_periods: u32,
    /// Publish `/clock` with the plant time.
    pub publish_clock: bool,
    /// If either actuator's commands go stale, both go safe (a hybrid half-driven can
    /// overshoot).
    pub safe_together: bool,
    /// Activate (lifecycle `configure` + `activate`) at start-up. Off by default: the bridge
    /// reads and publishes, and applies nothing until activated through `~/change_state`.
    pub autostart: bool,
    /// The joint's name in `joint_states`, the URDF and `/tf`.
    pub joint_name: String,
    /// Publish the arm's URDF on `/robot_description` (transient local), built from the model
    /// and the safety limits.
    pub robot_description: bool,
    /// The knee's transform on `/tf` this often [Hz] (0: none, e.g. with robot_state_publisher).
    pub tf_rate: f64,
    /// If set, on shutdown write the loop's timing figures as JSON to this file.
    pub stats_file: String,
    /// Before the first step, wait until this many subscribers have matched both the joint
    /// states and the PAM states (0: start at once).
    pub wait_for_subscribers: u32,
    pub safety: SafetyConfig,
    pub board: BoardParams,
    /// The board's calibration, raw counts to SI and back (`params/hardware.yaml`).
    pub hardware: Calibration,
    pub realtime: RealtimeParams,
    pub sim: SimConfig,
    /// `mode: sim`: the simulated arm's own model, a file in `params/model.yaml`'s keys
    /// (an arm that is not the model; empty: the arm is `model`). The suite block still
    /// announces `model`, the one the controllers and the planner use.
    pub sim_model_file: String,
    pub model: ModelParams,
}

impl PlantBridgeParams {
    /// The model the simulated arm follows: `sim_model_file`'s, or `model`.
    pub fn sim_model(&self) -> Result<ModelParams, String> {
        if self.sim_model_file.is_empty() {
            return Ok(self.model);
        }
        let text = std::fs::read_to_string(&self.sim_model_file).map_err(|e| {
            format!(
                "parameter `sim_model_file` = {:?}: cannot read it: {e}",
                self.sim_model_file
            )
        })?;
        let m = ModelParams::from_yaml(&text).map_err(|e| {
            format!(
                "parameter `sim_model_file` = {:?}: {e}",
                self.sim_model_file
            )
        })?;
        if (m.dt - self.model.dt).abs() > 1e-12 {
            return Err(format!(
                "parameter `sim_model_file` = {:?}: its dt = {} differs from `model.dt` = {}",
                self.sim_model_file, m.dt, self.model.dt
            ));
        }
        Ok(m)
    }
}

impl Default for PlantBridgeParams {
    fn default() -> Self {
        Self {
            mode: PlantMode::Sim,
            rate: 250.0,
            lockstep: false,
            lockstep_timeout: 0.2,
            command_timeout_periods: 3,
            publish_clock: true,
            safe_together: true,
            autostart: false,
            joint_name: "knee".into(),
            robot_description: true,
            tf_rate: 50.0,
            stats_file: String::new(),
            wait_for_subscribers: 0,
            safety: SafetyConfig::default(),
            board: BoardParams::default(),
            hardware: Calibration::default(),
            realtime: RealtimeParams::default(),
            sim: SimConfig::default(),
            sim_model_file: String::new(),
            model: ModelParams::default(),
        }
    }
}

impl NodeParams for PlantBridgeParams {
    fn validate(&self) -> Result<(), String> {
        if !(self.rate.is_finite() && self.rate >= 1.0 && self.rate <= 5000.0) {
            return Err(format!(
                "parameter `rate` = {} is out of range: must be in [1, 5000] Hz",
                self.rate
            ));
        }
        if !(self.tf_rate.is_finite() && self.tf_rate >= 0.0 && self.tf_rate <= self.rate) {
            return Err(format!(
                "parameter `tf_rate` = {} is out of range: must be in [0, rate = {}] Hz",
                self.tf_rate, self.rate
            ));
        }
        if (self.rate * self.model.dt - 1.0).abs() > 1e-6 {
            return Err(format!(
                "parameters `rate` = {} and `model.dt` = {} disagree: rate must be 1 / dt",
                self.rate, self.model.dt
            ));
        }
        if !(self.lockstep_timeout.is_finite()
            && self.lockstep_timeout > 0.0
            && self.lockstep_timeout <= 10.0)
        {
            return Err(format!(
                "parameter `lockstep_timeout` = {} must be in (0, 10] s",
                self.lockstep_timeout
            ));
        }
        if self.command_timeout_periods == 0 {
            return Err("parameter `command_timeout_periods` = 0 must be >= 1".into());
        }
        if self.sim.substeps == 0 || self.sim.substeps > 1000 {
            return Err(format!(
                "parameter `sim.substeps` = {} must be in [1, 1000]",
                self.sim.substeps
            ));
        }
        let pulse = &self.sim.pulse;
        for (key, v) in [
            ("sim.pulse.start", pulse.start),
            ("sim.pulse.duration", pulse.duration),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("parameter `{key}` = {v} must be finite and >= 0"));
            }
        }
        if !(pulse.torque.is_finite() && pulse.torque.abs() <= 1000.0) {
            return Err(format!(
                "parameter `sim.pulse.torque` = {} must be in [-1000, 1000] N m",
                pulse.torque
            ));
        }
        if !(self.sim.motor_limit.is_finite() && self.sim.motor_limit >= 0.0) {
            return Err(format!(
                "parameter `sim.motor_limit` = {} must be finite and >= 0",
                self.sim.motor_limit
            ));
        }
        for (k, v) in [
            ("sim.noise.angle_std", self.sim.noise.angle_std),
            ("sim.noise.velocity_std", self.sim.noise.velocity_std),
            ("sim.noise.pressure_std", self.sim.noise.pressure_std),
            ("sim.noise.force_std", self.sim.noise.force_std),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("parameter `{k}` = {v} must be finite and >= 0"));
            }
        }
        let p = &self.model.pam;
        if !(self.sim.initial_pressure >= p.regulator_min
            && self.sim.initial_pressure <= p.regulator_max)
        {
            return Err(format!(
                "parameter `sim.initial_pressure` = {} is outside the regulator range",
                self.sim.initial_pressure
            ));
        }
        self.safety.validate().map_err(|e| e.to_string())?;
        if self.safety.pressure_max > p.regulator_max {
            return Err(format!(
                "parameter `safety.pressure_max` = {} is above the regulator's `model.pam.regulator_max` = {}",
                self.safety.pressure_max, p.regulator_max
            ));
        }
        let cutoff = self.board.velocity_cutoff;
        if !(cutoff.is_finite() && cutoff > 0.0 && cutoff < self.rate / 2.0) {
            return Err(format!(
                "parameter `board.velocity_cutoff` = {cutoff} must be in (0, rate/2) Hz"
            ));
        }
        if self.mode == PlantMode::Hardware {
            self.board
                .address
                .parse::<std::net::SocketAddr>()
                .map_err(|e| {
                    format!(
                        "parameter `board.address` = {}: {e} (want IP:PORT)",
                        self.board.address
                    )
                })?;
        }
        self.hardware.validate().map_err(|e| e.to_string())?;
        self.realtime.validate()?;
        self.model.validate().map_err(|e| format!("model.{e}"))?;
        if self.mode == PlantMode::Sim {
            self.sim_model()?;
        }
        Ok(())
    }

    fn runtime_keys() -> &'static [&'static str] {
        &[
            "lockstep_timeout",
            "command_timeout_periods",
            "publish_clock",
            "safe_together",
            "stats_file",
            "safety",
        ]
    }
}
