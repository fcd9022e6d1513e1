//! A planned trajectory as the controllers follow it: the step that holds at a time.

use crate::model::{Control, State};
use nalgebra::Matrix2x3;

/// A planned trajectory with its start time on the controllers' clock.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedTrajectory {
    pub plan_id: u64,
    /// Execution start [s] on the plant clock.
    pub start: f64,
    pub dt: f64,
    /// x_k, k < N.
    pub states: Vec<State>,
    /// u_k.
    pub controls: Vec<Control>,
    /// L_k.
    pub gains: Vec<Matrix2x3<f64>>,
}

fn step_angle(step: &PlanStep) -> f64 {
    step.dt * step.state[1]
}

/// Everything the controllers need of step k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanStep {
    pub index: usize,
    /// The plan's sampling time [s].
    pub dt: f64,
    pub state: State,
    pub control: Control,
    pub gain: Matrix2x3<f64>,
}

impl PlannedTrajectory {
    /// Number of steps N.
    pub fn len(&self) -> usize {
        self.controls.len()
    }

    /// Whether it has no steps.
    pub fn is_empty(&self) -> bool {
        self.controls.is_empty()
    }

    /// The end of execution [s].
    pub fn end(&self) -> f64 {
        self.start + self.len() as f64 * self.dt
    }

    /// What step k asks of the PAM: its torque now and one step later (by the valve lag
    /// `beta` of the planner's model), and the planned angle change over the step.
    pub fn pam_demand(step: &PlanStep, beta: f64) -> super::PamDemand {
        super::PamDemand {
            torque: step.state[2],
            next_torque: step.state[2] + beta * step.control[0],
            angle_step: step_angle(step),
        }
    }

    /// The step holding at time `t`: `None` before the start or after the end.
    pub fn step_at(&self, t: f64) -> Option<PlanStep> {
        let rel = t - self.start;
        // A sample stamped exactly on t_k belongs to step k despite rounding.
        let k = (rel / self.dt + 1e-6).floor();
        if k.is_nan() || k < 0.0 || k as usize >= self.len() {
            return None;
        }
        let index = k as usize;
        Some(PlanStep {
            index,
            dt: self.dt,
            state: self.states[index],
            control: self.controls[index],
            gain: self.gains[index],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_by_time() {
        let n = 10;
        let p = PlannedTrajectory {
            plan_id: 1,
            start: 2.0,
            dt: 0.004,
            states: (0..n).map(|k| State::new(k as f64, 0.0, 0.0)).collect(),
            controls: vec![Control::zeros(); n],
            gains: vec![Matrix2x3::zeros(); n],
        };
        assert!(p.step_at(1.999).is_none());
        assert_eq!(p.step_at(2.0).unwrap().index, 0);
        assert_eq!(p.step_at(2.0 + 3.0 * 0.004).unwrap().index, 3);
        assert_eq!(p.step_at(2.0 + 9.5 * 0.004).unwrap().index, 9);
        assert!(p.step_at(2.04).is_none());
        assert!(p.step_at(f64::NAN).is_none());
    }
}
