//! The two controllers' laws as [`StepLaw`]s: the PAM converter (eq. 6 feed-forward plus
//! the PI loop on the load cell) and the motor stabilizer (planned torque plus iLQG feedback,
//! the LQR near the upright).

use super::step::{Sample, StepLaw};
use super::{
    MotorController, MotorOutput, MotorSettings, PamController, PamPiGains, PlanStep,
    PlannedTrajectory,
};
use crate::lqr::LqrError;
use crate::model::pam::ClampFlags;
use crate::model::{HybridDynamics, ModelParams, State};

/// The PAM converter's command of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PamCommand {
    /// The plan whose step gave it; `None`: vented, no plan step holds.
    pub plan_id: Option<u64>,
    /// Regulator pressure [MPa].
    pub pressure: f64,
    pub feedforward: f64,
    pub correction: f64,
    /// The plan's PAM torque at this step [N m].
    pub desired_torque: f64,
    /// Clamped to the regulator range.
    pub saturated: bool,
    /// Where eq. 6's map was clamped.
    pub map: ClampFlags,
    /// No load-cell reading this step: feed-forward only.
    pub load_cell_missing: bool,
}

/// The PAM converter's law.
#[derive(Debug, Clone)]
pub struct PamLaw {
    controller: PamController,
    beta: f64,
    dt: f64,
}

impl PamLaw {
    pub fn new(model: &ModelParams, gains: PamPiGains) -> Self {
        Self {
            controller: PamController::new(model, gains),
            beta: HybridDynamics::new(model).beta(),
            dt: model.dt,
        }
    }

    pub fn controller(&self) -> &PamController {
        &self.controller
    }

    /// New PI gains from the next step on (the integral kept).
    pub fn set_gains(&mut self, gains: PamPiGains) {
        self.controller.set_gains(gains);
    }
}

impl StepLaw for PamLaw {
    type Output = PamCommand;

    fn restart(&mut self) {
        self.controller.reset();
    }

    fn command(&mut self, s: &Sample, step: Option<(u64, &PlanStep)>) -> PamCommand {
        let Some((plan_id, st)) = step else {
            return self.safe();
        };
        let demand = PlannedTrajectory::pam_demand(st, self.beta);
        // Without a recent load-cell reading the PI loop holds (feed-forward only).
        let measured = s.pam_torque.unwrap_or(demand.torque);
        let out = self.controller.next(&demand, s.theta, measured, self.dt);
        PamCommand {
            plan_id: Some(plan_id),
            pressure: out.pressure,
            feedforward: out.feedforward,
            correction: out.correction,
            desired_torque: demand.torque,
            saturated: out.saturated,
            map: out.map_flags,
            load_cell_missing: s.pam_torque.is_none(),
        }
    }

    fn safe(&mut self) -> PamCommand {
        let out = self.controller.safe();
        PamCommand {
            plan_id: None,
            pressure: out.pressure,
            feedforward: 0.0,
            correction: 0.0,
            desired_torque: 0.0,
            saturated: false,
            map: ClampFlags::default(),
            load_cell_missing: false,
        }
    }
}

/// The motor stabilizer's command of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorCommand {
    /// The plan whose step gave it, if any.
    pub plan_id: Option<u64>,
    pub output: MotorOutput,
}

/// The motor stabilizer's law.
#[derive(Debug, Clone)]
pub struct MotorLaw {
    controller: MotorController,
}

impl MotorLaw {
    pub fn new(model: &ModelParams, settings: MotorSettings) -> Result<Self, LqrError> {
        Ok(Self {
            controller: MotorController::new(model, settings)?,
        })
    }

    pub fn controller(&self) -> &MotorController {
        &self.controller
    }

    /// New settings from the next step on (the hold kept).
    pub fn set_settings(
        &mut self,
        model: &ModelParams,
        settings: MotorSettings,
    ) -> Result<(), LqrError> {
        self.controller.set_settings(model, settings)
    }
}

impl StepLaw for MotorLaw {
    type Output = MotorCommand;

    fn restart(&mut self) {}

    fn command(&mut self, s: &Sample, step: Option<(u64, &PlanStep)>) -> MotorCommand {
        // Without this step's load-cell reading, the PAM torque deviation counts as zero.
        let tau_p = s
            .pam_torque
            .unwrap_or_else(|| step.map_or(0.0, |(_, st)| st.state[2]));
        let x = State::new(s.theta, s.theta_dot, tau_p);
        MotorCommand {
            plan_id: step.map(|(id, _)| id),
            output: self.controller.next(&x, step.map(|(_, st)| st)),
        }
    }

    fn safe(&mut self) -> MotorCommand {
        MotorCommand {
            plan_id: None,
            output: self.controller.safe_while_blind(),
        }
    }
}
