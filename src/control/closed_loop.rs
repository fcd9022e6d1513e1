//! The whole control loop without any middleware: a plant, the PAM converter and the motor
//! stabilizer following a plan, step for step as the nodes do in lockstep. For tests and for
//! tuning the controllers.

use super::laws::{MotorLaw, PamLaw};
use super::step::{Arrival, ControllerStep, Sample};
use super::{MotorSettings, PamPiGains, PlannedTrajectory};
use crate::lqr::LqrError;
use crate::model::ModelParams;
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
    let mut ctl = Controllers::new(model, pi, motor)?;
    let mut offered = 0;
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let m = plant.read()?;
        while offered < plans.len() && plans[offered].0 <= m.time {
            ctl.offer(plans[offered].1.clone());
            offered += 1;
        }
        let sample = ctl.step(plant, &m)?;
        out.push(sample);
        plant.advance(dt)?;
    }
    Ok(out)
}

/// What a receding-horizon run did besides the samples.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MpcRunStats {
    /// Wall time of each cycle [s] (measured here, outside the core's loop).
    pub cycle_seconds: Vec<f64>,
    /// Iterations of each cycle.
    pub iterations: Vec<usize>,
    /// Cycles skipped by `run_cycle` (a forced overrun).
    pub skipped: usize,
    /// Steps at which the controllers had neither a policy nor the plan to follow (and went
    /// safe).
    pub steps_without_policy: usize,
    /// The first of them.
    pub first_step_without_policy: Option<usize>,
}

/// Runs a task by receding horizon: `plan` (the MPC's own plan, as the planner publishes it
/// before its first cycle) is offered first; at every step the MPC re-plans from the
/// measured state (`theta`, `theta_dot` and the PAM torque) and its policy is offered to the
/// controllers for the next step on, as a policy from the planner node arrives one cycle
/// after the joint state it was planned from. `run_cycle(step)` says whether the cycle of a
/// step runs (false: it overran, and the controllers keep the last policy; once it has run
/// out, the plan). The PI integral carries on from one policy to the next (they share a
/// plan id).
#[allow(clippy::too_many_arguments)]
pub fn run_mpc<P: Plant>(
    plant: &mut P,
    model: &ModelParams,
    plan: PlannedTrajectory,
    mpc: &mut crate::mpc::Mpc,
    pi: PamPiGains,
    motor: MotorSettings,
    steps: usize,
    mut run_cycle: impl FnMut(usize) -> bool,
) -> Result<(Vec<LoopSample>, MpcRunStats), ClosedLoopError> {
    let dt = model.dt;
    let mut ctl = Controllers::new(model, pi, motor)?;
    ctl.offer(plan);
    let mut stats = MpcRunStats::default();
    let mut out = Vec::with_capacity(steps);
    let mut pending: Option<PlannedTrajectory> = None;
    for j in 0..steps {
        let m = plant.read()?;
        if let Some(p) = pending.take() {
            ctl.offer(p);
        }
        let first = j == 0;
        if first || !mpc.finished(m.time) {
            if first || run_cycle(j) {
                // As the planner's MPC thread gets it (`ArmState::state`).
                let x = crate::model::measured_state(
                    model,
                    m.theta,
                    m.theta_dot,
                    m.pam_torque,
                    m.pressure,
                );
                let t0 = std::time::Instant::now();
                let c = mpc.cycle(m.time, x)?;
                stats.cycle_seconds.push(t0.elapsed().as_secs_f64());
                if let Some(c) = c {
                    stats.iterations.push(c.iterations);
                    // The first policy is there before the first command (it is the plan).
                    if first {
                        ctl.offer(c.policy);
                    } else {
                        pending = Some(c.policy);
                    }
                }
            } else {
                stats.skipped += 1;
            }
        }
        let sample = ctl.step(plant, &m)?;
        if ctl.following.is_none() {
            stats.steps_without_policy += 1;
            stats.first_step_without_policy.get_or_insert(j);
        }
        out.push(sample);
        plant.advance(dt)?;
    }
    Ok((out, stats))
}

/// The PAM converter and the motor stabilizer, each with its own plan handling as in its
/// node ([`ControllerStep`]), fed the same plans: one control step as the nodes take it, for
/// a caller that puts something between the command and the plant (the safety layer, a
/// fault).
pub struct Controllers {
    pam: ControllerStep<PamLaw>,
    motor: ControllerStep<MotorLaw>,
    /// The id of the plan that gave this step's step, if any.
    following: Option<u64>,
}

impl Controllers {
    pub fn new(
        model: &ModelParams,
        pi: PamPiGains,
        motor: MotorSettings,
    ) -> Result<Self, LqrError> {
        Ok(Self {
            pam: ControllerStep::new(PamLaw::new(model, pi)),
            motor: ControllerStep::new(MotorLaw::new(model, motor)?),
            following: None,
        })
    }

    /// A plan (or a policy) as it arrives on the trajectory topic, to both controllers
    /// ([`ControllerStep::receive`]).
    pub fn offer(&mut self, plan: PlannedTrajectory) -> Arrival {
        self.pam.receive(plan.clone());
        self.motor.receive(plan)
    }

    /// The plan being followed, if any.
    pub fn current(&self) -> Option<&PlannedTrajectory> {
        self.motor.current()
    }

    /// One control step at measurement `m`, written to `plant`.
    fn step<P: Plant>(
        &mut self,
        plant: &mut P,
        m: &Measurement,
    ) -> Result<LoopSample, ClosedLoopError> {
        let command = self.command(m);
        plant.write(&command)?;
        Ok(LoopSample {
            t: m.time,
            theta: m.theta,
            theta_dot: m.theta_dot,
            pam_torque: m.pam_torque,
            pressure_command: command.pressure,
            motor_torque: command.motor_torque,
            measured: *m,
        })
    }

    /// The commands of one control step at measurement `m`, the load cell's reading
    /// included.
    pub fn command(&mut self, m: &Measurement) -> Command {
        self.command_at(&Sample {
            t: m.time,
            theta: m.theta,
            theta_dot: m.theta_dot,
            pam_torque: Some(m.pam_torque),
        })
    }

    /// The commands of one control step at `sample` (its load-cell reading may be missing,
    /// as a node's may).
    pub fn command_at(&mut self, sample: &Sample) -> Command {
        let (pam, _) = self.pam.step(sample);
        let (motor, _) = self.motor.step(sample);
        self.following = motor.plan_id;
        Command {
            pressure: pam.pressure,
            motor_torque: motor.output.torque,
        }
    }
}

/// A closed-loop run could not start or continue.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClosedLoopError {
    #[error(transparent)]
    Lqr(#[from] LqrError),
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error(transparent)]
    Mpc(#[from] crate::mpc::MpcError),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Control, State};
    use crate::plant::{SimConfig, SimPlant};
    use nalgebra::Matrix2x3;

    /// A plan that holds the arm at 0.3 rad with the PAM: the PI integral builds up.
    fn holding(id: u64, start: f64) -> PlannedTrajectory {
        let x = State::new(0.3, 0.0, 25.0);
        PlannedTrajectory::task_only(
            id,
            start,
            0.004,
            vec![x; 100],
            vec![Control::zeros(); 100],
            vec![Matrix2x3::zeros(); 100],
        )
    }

    #[test]
    fn the_pi_integral_carries_on_into_a_policy_of_the_same_plan_and_restarts_for_another() {
        let model = ModelParams::default();
        let mut plant = SimPlant::new(&model, &SimConfig::default());
        let mut ctl =
            Controllers::new(&model, PamPiGains::default(), MotorSettings::default()).unwrap();
        ctl.offer(holding(1, 0.0));
        let mut run = |ctl: &mut Controllers, steps: usize| {
            for _ in 0..steps {
                let m = plant.read().unwrap();
                ctl.step(&mut plant, &m).unwrap();
                plant.advance(model.dt).unwrap();
            }
        };
        run(&mut ctl, 20);
        let before = ctl.pam.law().controller().integral();
        assert!(before.abs() > 1e-3, "no integral built up: {before}");
        // The next policy of plan 1 takes over at 0.1 s: the integral goes on.
        ctl.offer(holding(1, 0.1));
        run(&mut ctl, 6);
        assert_eq!(
            ctl.following,
            Some(1),
            "{:?}",
            ctl.current().map(|p| (p.plan_id, p.start))
        );
        let carried = ctl.pam.law().controller().integral();
        assert!(
            carried.abs() > before.abs() * 0.5,
            "{carried} after {before}"
        );
        // Another plan restarts it at its takeover (the read at 0.2 s, step 50).
        ctl.offer(holding(2, 0.2));
        run(&mut ctl, 24);
        let carried = ctl.pam.law().controller().integral();
        assert_eq!(ctl.following, Some(1));
        run(&mut ctl, 1);
        assert_eq!(ctl.following, Some(2));
        assert!(
            ctl.pam.law().controller().integral().abs() < carried.abs() * 0.2,
            "{}",
            ctl.pam.law().controller().integral()
        );
    }
}
