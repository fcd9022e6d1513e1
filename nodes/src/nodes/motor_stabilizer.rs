//! The motor/LQR stabilizer node: the planned motor torque plus the iLQG feedback along the
//! plan; near the upright an LQR takes over (and holds the arm up once a swing-up ends);
//! clamped to the motor limit; zero torque with no plan.

use super::control_loop::{self, ArmSample, ControlLaw, ControllerParams};
use super::NodeError;
use crate::ros::params::NodeParams;
use crate::ros::RosNode;
use crate::topics;
use pe_hybrid::control::{MotorController, MotorMode, MotorSettings, PlannedTrajectory};
use pe_hybrid::model::ModelParams;
use pe_hybrid::State;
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
    pub motor: MotorSettings,
    pub model: ModelParams,
}

impl Default for MotorStabilizerParams {
    fn default() -> Self {
        Self {
            period: 0.004,
            stale_periods: 3,
            motor: MotorSettings::default(),
            model: ModelParams::default(),
        }
    }
}

impl NodeParams for MotorStabilizerParams {
    fn validate(&self) -> Result<(), String> {
        control_loop::validate_timing(self.period, self.stale_periods, self.model.dt)?;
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

struct MotorLaw {
    controller: MotorController,
}

fn mode_code(m: MotorMode) -> u8 {
    match m {
        MotorMode::Safe => MotorCommand::MODE_SAFE,
        MotorMode::Plan => MotorCommand::MODE_PLAN,
        MotorMode::Lqr => MotorCommand::MODE_LQR,
    }
}

impl ControlLaw for MotorLaw {
    type Msg = MotorCommand;
    type Params = MotorStabilizerParams;
    type Status = MotorStatus;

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

    fn reconfigure(&mut self, p: &MotorStabilizerParams) -> Result<(), String> {
        self.controller
            .set_settings(&p.model, p.motor)
            .map_err(|e| e.to_string())
    }

    fn new_plan(&mut self, _plan: &PlannedTrajectory) {}

    fn command(
        &mut self,
        header: Header,
        s: &ArmSample,
        plan: Option<&PlannedTrajectory>,
    ) -> (MotorCommand, MotorStatus) {
        let step = plan.and_then(|p| p.step_at(s.t).map(|st| (p.plan_id, st)));
        let plan_id = step.map_or(0, |(id, _)| id);
        // Without this step's load-cell reading, the PAM torque deviation counts as zero.
        let tau_p = s
            .pam_torque
            .unwrap_or_else(|| step.map_or(0.0, |(_, st)| st.state[2]));
        let x = State::new(s.theta, s.theta_dot, tau_p);
        let out = self.controller.next(&x, step.as_ref().map(|(_, st)| st));
        let msg = MotorCommand {
            header,
            plan_id,
            torque: out.torque,
            feedforward: out.feedforward,
            feedback: out.feedback,
            mode: mode_code(out.mode),
            saturated: out.saturated,
        };
        let status = MotorStatus {
            mode: out.mode,
            plan_id,
            saturated: out.saturated,
        };
        (msg, status)
    }

    const CONTROLLER_STATE: bool = true;

    fn controller_state(
        &self,
        s: &ArmSample,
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

    fn safe(&mut self, header: Header) -> MotorCommand {
        let out = self.controller.safe_while_blind();
        MotorCommand {
            header,
            plan_id: 0,
            torque: out.torque,
            feedforward: 0.0,
            feedback: 0.0,
            mode: MotorCommand::MODE_SAFE,
            saturated: false,
        }
    }
}

pub async fn run() -> Result<(), NodeError> {
    let rn = RosNode::<MotorStabilizerParams>::start("motor_stabilizer", "/pe_arm")
        .map_err(NodeError::Config)?;
    control_loop::run(rn, topics::MOTOR_COMMAND, |p: &MotorStabilizerParams| {
        Ok(MotorLaw {
            controller: MotorController::new(&p.model, p.motor).map_err(|e| e.to_string())?,
        })
    })
    .await
}
