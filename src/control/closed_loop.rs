//! The whole control loop without any middleware: a plant, the PAM converter and the motor
//! stabilizer following a plan, step for step as the nodes do in lockstep. For tests and for
//! tuning the controllers.

use super::{
    MotorController, MotorSettings, PamController, PamPiGains, PlanFollower, PlannedTrajectory,
    Switch,
};
use crate::lqr::LqrError;
use crate::model::{HybridDynamics, ModelParams, State};
use crate::plant::{Command, Measurement, Plant, PlantError};

/// One step of a closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSample {
    pub t: f64,
    pub theta: f64,
    pub theta_dot: f64,
    pub pam_torque: f64,
    pub pressure_command: f64,
    pub motor_torque: f64,
    /// Everything the sensors gave this step.
    pub measured: Measurement,
}

/// Runs `plan` (starting at plant time `plan.start`) on `plant` for `steps` steps of `dt`.
pub fn run<P: Plant>(
    plant: &mut P,
    model: &ModelParams,
    plan: &PlannedTrajectory,
    pi: PamPiGains,
    motor: MotorSettings,
    steps: usize,
) -> Result<Vec<LoopSample>, ClosedLoopError> {
    run_plans(
        plant,
        model,
        &[(f64::NEG_INFINITY, plan.clone())],
        pi,
        motor,
        steps,
    )
}

/// Runs `plans`, each offered to the controllers at the plant time beside it (as it would
/// arrive on the trajectory topic): a plan offered while another runs takes over at its own
/// start ([`PlanFollower`]). The PI loop restarts when a plan takes over, as in the node.
pub fn run_plans<P: Plant>(
    plant: &mut P,
    model: &ModelParams,
    plans: &[(f64, PlannedTrajectory)],
    pi: PamPiGains,
    motor: MotorSettings,
    steps: usize,
) -> Result<Vec<LoopSample>, ClosedLoopError> {
    let dt = model.dt;
    let dynamics = HybridDynamics::new(model);
    let mut pam = PamController::new(model, pi);
    let mut mot = MotorController::new(model, motor)?;
    let mut follower = PlanFollower::new();
    let mut offered = 0;
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let m = plant.read()?;
        while offered < plans.len() && plans[offered].0 <= m.time {
            follower.offer(plans[offered].1.clone());
            offered += 1;
        }
        if follower.advance(m.time) != Switch::None {
            pam.reset();
        }
        let step = follower.current().and_then(|p| p.step_at(m.time));
        let pressure = match &step {
            Some(s) => {
                let demand = PlannedTrajectory::pam_demand(s, dynamics.beta());
                pam.next(&demand, m.theta, m.pam_torque, dt).pressure
            }
            None => pam.safe().pressure,
        };
        let torque = mot
            .next(
                &State::new(m.theta, m.theta_dot, m.pam_torque),
                step.as_ref(),
            )
            .torque;
        plant.write(&Command {
            pressure,
            motor_torque: torque,
        })?;
        out.push(LoopSample {
            t: m.time,
            theta: m.theta,
            theta_dot: m.theta_dot,
            pam_torque: m.pam_torque,
            pressure_command: pressure,
            motor_torque: torque,
            measured: m,
        });
        plant.advance(dt)?;
    }
    Ok(out)
}

/// A closed-loop run could not start or continue.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClosedLoopError {
    #[error(transparent)]
    Lqr(#[from] LqrError),
    #[error(transparent)]
    Plant(#[from] PlantError),
}
