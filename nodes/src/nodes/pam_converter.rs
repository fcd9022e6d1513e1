//! The PAM pressure converter node: each control period, the pressure for the planned PAM
//! torque (MODEL.md eq. 6 at the measured angle, laxity and tendon spring included) plus a
//! PI loop on the load cell's torque, clamped to the regulator range; vented with no plan.

use super::control_loop::{self, ArmSample, ControlLaw, ControllerParams, Status};
use super::NodeError;
use crate::ros::params::NodeParams;
use crate::ros::RosNode;
use crate::topics;
use pe_hybrid::control::{PamController, PamPiGains, PlannedTrajectory};
use pe_hybrid::model::{HybridDynamics, ModelParams};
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
    pub pi: PamPiGains,
    pub model: ModelParams,
}

impl Default for PamConverterParams {
    fn default() -> Self {
        Self {
            period: 0.004,
            stale_periods: 3,
            pi: PamPiGains::default(),
            model: ModelParams::default(),
        }
    }
}

impl NodeParams for PamConverterParams {
    fn validate(&self) -> Result<(), String> {
        control_loop::validate_timing(self.period, self.stale_periods)?;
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
}

impl ControllerParams for PamConverterParams {
    fn period(&self) -> f64 {
        self.period
    }
    fn stale_periods(&self) -> u32 {
        self.stale_periods
    }
}

struct PamLaw {
    controller: PamController,
    dynamics: HybridDynamics,
    period: f64,
}

impl ControlLaw for PamLaw {
    type Msg = PressureCommand;

    fn new_plan(&mut self, _plan: &PlannedTrajectory) {
        self.controller.reset();
    }

    fn command(
        &mut self,
        header: Header,
        s: &ArmSample,
        plan: Option<&PlannedTrajectory>,
    ) -> (PressureCommand, Status) {
        let step = plan.and_then(|p| p.step_at(s.t).map(|st| (p.plan_id, st)));
        let Some((plan_id, st)) = step else {
            let msg = self.safe(header);
            return (
                msg,
                Status {
                    level: DiagnosticStatus::OK,
                    message: "idle: PAM vented".into(),
                    values: vec![],
                },
            );
        };
        let demand = PlannedTrajectory::pam_demand(&st, self.dynamics.beta());
        let planned = demand.torque;
        // Without a recent load-cell reading the PI loop holds (feed-forward only).
        let measured = s.pam_torque.unwrap_or(planned);
        let out = self
            .controller
            .next(&demand, s.theta, measured, self.period);
        let mut status = Status {
            level: DiagnosticStatus::OK,
            message: format!("following plan {plan_id}"),
            values: vec![("pressure", format!("{:.4}", out.pressure))],
        };
        if out.saturated || out.map_flags.any() {
            status.level = DiagnosticStatus::WARN;
            let flags = out.map_flags.describe();
            status.message = format!(
                "plan {plan_id}: {}{}{}",
                if out.saturated {
                    "pressure clamped to the regulator range"
                } else {
                    ""
                },
                if out.saturated && !flags.is_empty() {
                    "; "
                } else {
                    ""
                },
                flags
            );
        }
        if s.pam_torque.is_none() {
            status
                .values
                .push(("load_cell", "missing for this step".into()));
        }
        let msg = PressureCommand {
            header,
            plan_id,
            pressure: out.pressure,
            feedforward: out.feedforward,
            correction: out.correction,
            desired_torque: planned,
            saturated: out.saturated,
        };
        (msg, status)
    }

    fn safe(&mut self, header: Header) -> PressureCommand {
        let out = self.controller.safe();
        PressureCommand {
            header,
            plan_id: 0,
            pressure: out.pressure,
            feedforward: 0.0,
            correction: 0.0,
            desired_torque: 0.0,
            saturated: false,
        }
    }
}

pub async fn run() -> Result<(), NodeError> {
    let rn = RosNode::<PamConverterParams>::start("pam_converter", "/pe_arm")
        .map_err(NodeError::Config)?;
    control_loop::run(rn, topics::PRESSURE_COMMAND, |p: &PamConverterParams| {
        Ok(PamLaw {
            controller: PamController::new(&p.model, p.pi),
            dynamics: HybridDynamics::new(&p.model),
            period: p.period,
        })
    })
    .await
}
