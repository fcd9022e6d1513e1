//! The PAM pressure converter node: each control period, the pressure for the planned PAM
//! torque (docs/model.md §3, eq. 6 at the measured angle, laxity and tendon spring included) plus a
//! PI loop on the load cell's torque, clamped to the regulator range; vented with no plan.

use super::control_loop::{self, ControlLaw, ControllerParams};
use super::NodeError;
use crate::ros::params::NodeParams;
use crate::ros::RosNode;
use crate::topics;
use pe_hybrid::control::laws::{PamCommand, PamLaw};
use pe_hybrid::control::PamPiGains;
use pe_hybrid::model::pam::ClampFlags;
use pe_hybrid::model::ModelParams;
use pe_hybrid_msgs::{DiagnosticStatus, Header, PressureCommand};
use serde::{Deserialize, Serialize};

/// The converter's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PamConverterParams {
    /// Control period [s] (the plant's rate).
    pub period: f64,
    /// Joint states missing this many periods: safe command.
    pub stale_periods: u32,
    /// The joint driven, as the joint states name it (the plant bridge's `joint_name`).
    pub joint_name: String,
    pub pi: PamPiGains,
    pub model: ModelParams,
}

impl Default for PamConverterParams {
    fn default() -> Self {
        Self {
            period: 0.004,
            stale_periods: 3,
            joint_name: crate::topics::JOINT.into(),
            pi: PamPiGains::default(),
            model: ModelParams::default(),
        }
    }
}

impl NodeParams for PamConverterParams {
    fn validate(&self) -> Result<(), String> {
        control_loop::validate_timing(self.period, self.stale_periods, self.model.dt)?;
        control_loop::validate_joint_name(&self.joint_name)?;
        for (k, v) in [
            ("pi.kp", self.pi.kp),
            ("pi.ki", self.pi.ki),
            ("pi.integral_limit", self.pi.integral_limit),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("parameter `{k}` = {v} must be finite and >= 0"));
            }
        }
        self.model.validate().map_err(|e| format!("model.{e}"))
    }

    fn runtime_keys() -> &'static [&'static str] {
        &["pi", "stale_periods"]
    }
}

impl ControllerParams for PamConverterParams {
    fn period(&self) -> f64 {
        self.period
    }
    fn stale_periods(&self) -> u32 {
        self.stale_periods
    }
    fn suite(&self) -> pe_hybrid::suite::SuiteBlock {
        pe_hybrid::suite::SuiteBlock::new(&self.model, None)
    }
    fn joint_name(&self) -> &str {
        &self.joint_name
    }
}

/// The converter's status of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PamStatus {
    Idle,
    Following {
        plan_id: u64,
        saturated: bool,
        map: ClampFlags,
        load_cell_missing: bool,
    },
}

impl std::fmt::Display for PamStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            PamStatus::Idle => write!(f, "idle: PAM vented"),
            PamStatus::Following {
                plan_id,
                saturated,
                map,
                load_cell_missing,
            } => {
                if !saturated && !map.any() {
                    write!(f, "following plan {plan_id}")?;
                } else {
                    write!(f, "plan {plan_id}: ")?;
                    if saturated {
                        write!(f, "pressure clamped to the regulator range")?;
                    }
                    if saturated && map.any() {
                        write!(f, "; ")?;
                    }
                    write!(f, "{}", map.describe())?;
                }
                if load_cell_missing {
                    write!(f, " (load cell missing: feed-forward only)")?;
                }
                Ok(())
            }
        }
    }
}

/// The converter node's law: [`PamLaw`] with its messages.
pub struct PamNode;

impl ControlLaw for PamNode {
    type Core = PamLaw;
    type Msg = PressureCommand;
    type Params = PamConverterParams;
    type Status = PamStatus;

    fn core(p: &PamConverterParams) -> Result<PamLaw, String> {
        Ok(PamLaw::new(&p.model, p.pi))
    }

    fn reconfigure(core: &mut PamLaw, p: &PamConverterParams) -> Result<(), String> {
        core.set_gains(p.pi);
        Ok(())
    }

    fn message(header: Header, out: &PamCommand) -> PressureCommand {
        PressureCommand {
            header,
            plan_id: out.plan_id.unwrap_or(0),
            pressure: out.pressure,
            feedforward: out.feedforward,
            correction: out.correction,
            desired_torque: out.desired_torque,
            saturated: out.saturated,
        }
    }

    fn status(out: &PamCommand) -> PamStatus {
        match out.plan_id {
            None => PamStatus::Idle,
            Some(plan_id) => PamStatus::Following {
                plan_id,
                saturated: out.saturated,
                map: out.map,
                load_cell_missing: out.load_cell_missing,
            },
        }
    }

    fn level(s: &PamStatus) -> u8 {
        match s {
            PamStatus::Following { saturated, map, .. } if *saturated || map.any() => {
                DiagnosticStatus::WARN
            }
            _ => DiagnosticStatus::OK,
        }
    }

    fn values(m: &PressureCommand) -> Vec<(&'static str, String)> {
        vec![
            ("pressure", format!("{:.4}", m.pressure)),
            ("desired_torque", format!("{:.3}", m.desired_torque)),
        ]
    }
}

pub async fn run() -> Result<(), NodeError> {
    let rn = RosNode::<PamConverterParams>::start("pam_converter", "/pe_arm")
        .map_err(NodeError::Config)?;
    control_loop::run::<PamNode>(rn, topics::PRESSURE_COMMAND).await
}
