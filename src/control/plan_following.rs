//! A planned trajectory as the controllers follow it: the step that holds at a time.

use crate::model::{Control, State};
use crate::phases::{Phase, PhaseSpan};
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
    /// Where the lead-in, the task and the controlled end lie.
    pub span: PhaseSpan,
    /// |tau_m| in the lead-in and the end [N m] (infinite: none).
    pub gentle_motor_limit: f64,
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
    pub phase: Phase,
    /// The motor limit of this step, when it is tighter than the stabilizer's own [N m].
    pub motor_limit: Option<f64>,
}

impl PlanStep {
    /// The arm's deviation `x - state` from this step, the PAM's part 0 where both the
    /// measured and the planned torque pull nothing (`x[2] <= 0`, `state[2] < 0`): a slack
    /// wire's load cell does not say how far the muscle has filled.
    pub fn deviation(&self, x: &State) -> State {
        let mut d = x - self.state;
        if x[2] <= 0.0 && self.state[2] < 0.0 {
            d[2] = 0.0;
        }
        d
    }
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

    /// Whether nothing of it holds any longer at `t`: after its last step, unless it holds
    /// that step's state.
    pub fn finished(&self, t: f64) -> bool {
        !self.span.hold_at_end && self.step_index(t) >= self.len() as f64
    }

    /// The step `t` falls in, counted from the start (negative before it). A sample stamped
    /// exactly on t_k belongs to step k despite rounding: the same index decides whether a
    /// step is given and whether the plan has finished, so that there is no gap between.
    fn step_index(&self, t: f64) -> f64 {
        ((t - self.start) / self.dt + 1e-6).floor()
    }

    /// A plan that is all task, without a gentle limit (tests and offline plans).
    pub fn task_only(
        plan_id: u64,
        start: f64,
        dt: f64,
        states: Vec<State>,
        controls: Vec<Control>,
        gains: Vec<Matrix2x3<f64>>,
    ) -> Self {
        let n = controls.len();
        Self {
            plan_id,
            start,
            dt,
            states,
            controls,
            gains,
            span: PhaseSpan::task_only(n),
            gentle_motor_limit: f64::INFINITY,
        }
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

    /// The step holding at time `t`: `None` before the start or after the end, except that
    /// a plan that holds its end gives its last step, without feed-forward motion, from then
    /// on (phase `Hold`).
    pub fn step_at(&self, t: f64) -> Option<PlanStep> {
        let k = self.step_index(t);
        if k.is_nan() || k < 0.0 || self.is_empty() {
            return None;
        }
        let (index, phase) = if (k as usize) < self.len() {
            (k as usize, self.span.phase(k as usize))
        } else if self.span.hold_at_end {
            (self.len() - 1, Phase::Hold)
        } else {
            return None;
        };
        let mut state = self.states[index];
        let mut control = self.controls[index];
        if phase == Phase::Hold {
            // Held where the last step is, at rest: no valve step ahead.
            state[1] = 0.0;
            control[0] = 0.0;
        }
        let motor_limit = (phase != Phase::Tracking && self.gentle_motor_limit.is_finite())
            .then_some(self.gentle_motor_limit);
        Some(PlanStep {
            index,
            dt: self.dt,
            state,
            control,
            gain: self.gains[index],
            phase,
            motor_limit,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_by_time() {
        let n = 10;
        let mut p = PlannedTrajectory::task_only(
            1,
            2.0,
            0.004,
            (0..n).map(|k| State::new(k as f64, 0.0, 0.0)).collect(),
            vec![Control::zeros(); n],
            vec![Matrix2x3::zeros(); n],
        );
        assert!(p.step_at(1.999).is_none());
        assert_eq!(p.step_at(2.0).unwrap().index, 0);
        assert_eq!(p.step_at(2.0 + 3.0 * 0.004).unwrap().index, 3);
        assert_eq!(p.step_at(2.0 + 9.5 * 0.004).unwrap().index, 9);
        assert!(p.step_at(2.04).is_none());
        assert!(p.step_at(f64::NAN).is_none());
        assert!(p.finished(2.04) && !p.finished(2.039));
        assert_eq!(p.step_at(2.0).unwrap().motor_limit, None);
        // Phases: a lead-in of 2 steps and an end of 3 under a gentle limit, then a hold.
        p.span = PhaseSpan {
            tracking_start: 2,
            tracking_end: 7,
            hold_at_end: true,
        };
        p.gentle_motor_limit = 30.0;
        let at = |k: f64| p.step_at(2.0 + k * 0.004).unwrap();
        assert_eq!(
            (at(1.0).phase, at(1.0).motor_limit),
            (Phase::LeadIn, Some(30.0))
        );
        assert_eq!(
            (at(2.0).phase, at(2.0).motor_limit),
            (Phase::Tracking, None)
        );
        assert_eq!(
            (at(7.0).phase, at(7.0).motor_limit),
            (Phase::End, Some(30.0))
        );
        let held = p.step_at(100.0).unwrap();
        assert_eq!(
            (held.phase, held.index, held.state[0]),
            (Phase::Hold, 9, 9.0)
        );
        assert!(!p.finished(100.0));
    }
}
