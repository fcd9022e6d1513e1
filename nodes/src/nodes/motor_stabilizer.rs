//! The motor/LQR stabilizer node: the planned motor torque plus the iLQG feedback along the
//! plan; near the upright an LQR takes over (and holds the arm up once a swing-up ends);
//! clamped to the motor limit; zero torque with no plan.

use super::control_loop::{self, ControlLaw, ControllerParams};
use super::NodeError;
use crate::ros::params::NodeParams;
use crate::ros::RosNode;
use crate::topics;
use pe_hybrid::control::laws::{self, MotorLaw};
use pe_hybrid::control::{MotorMode, MotorSettings, PlannedTrajectory, Sample};
use pe_hybrid::model::ModelParams;
use pe_hybrid_msgs::{DiagnosticStatus, Header, JointTrajectoryControllerState, MotorCommand};
use serde::{Deserialize, Serialize};

/// The stabilizer's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorStabilizerParams {
    /// Control period [s].
    pub period: f64,
    /// Joint states missing this many periods: safe command.
    pub stale_periods: u32,
    /// The joint driven, as the joint states name it (the plant bridge's `joint_name`).
    pub joint_name: String,
    /// `~/controller_state` every this many control steps (5: 50 Hz at 250 Hz; 0: never).
    pub controller_state_every: u32,
    pub motor: MotorSettings,
    pub model: ModelParams,
}

impl Default for MotorStabilizerParams {
    fn default() -> Self {
        Self {
            period: 0.004,
            stale_periods: 3,
            joint_name: crate::topics::JOINT.into(),
            controller_state_every: 5,
            motor: MotorSettings::default(),
            model: ModelParams::default(),
        }
    }
}

impl NodeParams for MotorStabilizerParams {
    fn validate(&self) -> Result<(), String> {
        control_loop::validate_timing(self.period, self.stale_periods, self.model.dt)?;
        control_loop::validate_joint_name(&self.joint_name)?;
        let m = &self.motor;
        if !(m.motor_limit.is_finite() && m.motor_limit >= 0.0) {
            return Err(format!(
                "parameter `motor.motor_limit` = {} must be finite and >= 0",
                m.motor_limit
            ));
        }
        if !(m.lqr_capture_angle.is_finite()
            && m.lqr_capture_angle > 0.0
            && m.lqr_capture_angle < std::f64::consts::PI)
        {
            return Err(format!(
                "parameter `motor.lqr_capture_angle` = {} must be in (0, pi)",
                m.lqr_capture_angle
            ));
        }
        self.model.validate().map_err(|e| format!("model.{e}"))?;
        pe_hybrid::lqr::UprightLqr::new(&self.model, &m.lqr)
            .map(|_| ())
            .map_err(|e| format!("motor.lqr: {e}"))
    }

    fn runtime_keys() -> &'static [&'static str] {
        &["motor", "stale_periods"]
    }
}

impl ControllerParams for MotorStabilizerParams {
    fn period(&self) -> f64 {
        self.period
    }
    fn stale_periods(&self) -> u32 {
        self.stale_periods
    }
    fn suite(&self) -> pe_hybrid::suite::SuiteBlock {
        pe_hybrid::suite::SuiteBlock::new(&self.model, Some(self.motor.motor_limit))
    }
    fn joint_name(&self) -> &str {
        &self.joint_name
    }
    fn controller_state_every(&self) -> u32 {
        self.controller_state_every
    }
}

/// The stabilizer's status of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorStatus {
    pub mode: MotorMode,
    pub plan_id: u64,
    pub saturated: bool,
}

impl std::fmt::Display for MotorStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.mode, self.saturated) {
            (MotorMode::Safe, _) => write!(f, "idle: motor off"),
            (MotorMode::Plan, false) => write!(f, "following plan {}", self.plan_id),
            (MotorMode::Lqr, false) => write!(f, "LQR holding the upright"),
            (_, true) => write!(f, "torque clamped to the motor limit"),
        }
    }
}

fn mode_code(m: MotorMode) -> u8 {
    match m {
        MotorMode::Safe => MotorCommand::MODE_SAFE,
        MotorMode::Plan => MotorCommand::MODE_PLAN,
        MotorMode::Lqr => MotorCommand::MODE_LQR,
    }
}

/// The stabilizer node's law: [`MotorLaw`] with its messages.
pub struct MotorNode;

impl ControlLaw for MotorNode {
    type Core = MotorLaw;
    type Msg = MotorCommand;
    type Params = MotorStabilizerParams;
    type Status = MotorStatus;

    fn core(p: &MotorStabilizerParams) -> Result<MotorLaw, String> {
        MotorLaw::new(&p.model, p.motor).map_err(|e| e.to_string())
    }

    fn reconfigure(core: &mut MotorLaw, p: &MotorStabilizerParams) -> Result<(), String> {
        core.set_settings(&p.model, p.motor)
            .map_err(|e| e.to_string())
    }

    fn message(header: Header, out: &laws::MotorCommand) -> MotorCommand {
        let o = &out.output;
        MotorCommand {
            header,
            plan_id: out.plan_id.unwrap_or(0),
            torque: o.torque,
            feedforward: o.feedforward,
            feedback: o.feedback,
            mode: mode_code(o.mode),
            saturated: o.saturated,
        }
    }

    fn status(out: &laws::MotorCommand) -> MotorStatus {
        MotorStatus {
            mode: out.output.mode,
            plan_id: out.plan_id.unwrap_or(0),
            saturated: out.output.saturated,
        }
    }

    fn level(s: &MotorStatus) -> u8 {
        if s.saturated {
            DiagnosticStatus::WARN
        } else {
            DiagnosticStatus::OK
        }
    }

    fn values(m: &MotorCommand) -> Vec<(&'static str, String)> {
        vec![
            ("torque", format!("{:.3}", m.torque)),
            ("feedforward", format!("{:.3}", m.feedforward)),
            ("feedback", format!("{:.3}", m.feedback)),
        ]
    }

    const CONTROLLER_STATE: bool = true;

    fn controller_state(
        s: &Sample,
        plan: Option<&PlannedTrajectory>,
        cmd: &MotorCommand,
    ) -> Option<JointTrajectoryControllerState> {
        let plan = plan?;
        let step = plan.step_at(s.t)?;
        Some(crate::convert::controller_state_msg(
            cmd.header.clone(),
            &step,
            s.t - plan.start,
            (s.theta, s.theta_dot, s.pam_torque.unwrap_or(step.state[2])),
            cmd.torque,
        ))
    }
}

pub async fn run() -> Result<(), NodeError> {
    let rn = RosNode::<MotorStabilizerParams>::start("motor_stabilizer", "/pe_arm")
        .map_err(NodeError::Config)?;
    control_loop::run::<MotorNode>(rn, topics::MOTOR_COMMAND).await
}
