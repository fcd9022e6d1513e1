//! Scores of one executed plan, from what the topics carried: tracking over the task's
//! steps (after the lead-in, before the controlled end), the gentle phases' motor peaks, and
//! how the arm comes to rest after the task. `pe_request` prints them.

use serde::Serialize;

/// The arm counts as at rest below this speed [rad/s].
pub const REST_SPEED: f64 = 0.05;

/// Where a plan's phases lie on the plant clock [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseTimes {
    pub start: f64,
    pub tracking_start: f64,
    pub tracking_end: f64,
    pub end: f64,
    pub dt: f64,
}

impl PhaseTimes {
    /// From a trajectory message.
    pub fn of(msg: &pe_hybrid_msgs::HybridTrajectory) -> Self {
        let start = crate::ros::time::to_seconds(&msg.header.stamp);
        let at = |k: usize| start + k as f64 * msg.dt;
        Self {
            start,
            tracking_start: at(msg.tracking_start as usize),
            tracking_end: at(msg.tracking_end as usize),
            end: at(msg.len()),
            dt: msg.dt,
        }
    }
}

/// The scores.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ExecutionScore {
    /// Joint states scored (the task's steps).
    pub samples: usize,
    /// RMS of theta - theta_ref over the task [rad].
    pub rms_error: f64,
    pub max_abs_error: f64,
    /// The state at the task's end.
    pub final_theta: f64,
    pub final_theta_dot: f64,
    /// PAM share of |torque| over the task: sum tau_p / (sum tau_p + sum |tau_m|), with the
    /// load cell's PAM torque and the motor commands.
    pub pam_share: f64,
    pub lead_in_seconds: f64,
    pub end_seconds: f64,
    /// max |tau_m| commanded in the lead-in and in the end [N m].
    pub lead_in_max_motor: f64,
    pub end_max_motor: f64,
    /// max |tau_m| commanded over the task [N m].
    pub task_max_motor: f64,
    /// The state when the plan ended.
    pub plan_end_theta: f64,
    pub plan_end_theta_dot: f64,
    /// From the task's end to the last moment the arm moved faster than [`REST_SPEED`],
    /// in what was watched (the plan, and the hold after it) [s].
    pub rest_after: f64,
    /// After the plan: how long it was watched, the largest speed, and how far the angle
    /// moved from where the plan left it.
    pub after_seconds: f64,
    pub after_max_speed: f64,
    pub after_max_drift: f64,
}

/// Accumulates [`ExecutionScore`] from the samples as they come.
#[derive(Debug, Clone)]
pub struct Scorer {
    times: PhaseTimes,
    /// The steps `[tracking_start, tracking_end)` and N, from `times`.
    steps: (usize, usize, usize),
    reference: Vec<f64>,
    sum2: f64,
    pam_sum: f64,
    motor_sum: f64,
    /// The last step at or after the task's end with the arm moving.
    last_moving: Option<usize>,
    score: ExecutionScore,
}

impl Scorer {
    pub fn new(times: PhaseTimes, reference: Vec<f64>) -> Self {
        let k = |t: f64| ((t - times.start) / times.dt).round() as usize;
        Self {
            times,
            steps: (k(times.tracking_start), k(times.tracking_end), k(times.end)),
            reference,
            sum2: 0.0,
            pam_sum: 0.0,
            motor_sum: 0.0,
            last_moving: None,
            score: ExecutionScore {
                lead_in_seconds: times.tracking_start - times.start,
                end_seconds: times.end - times.tracking_end,
                ..Default::default()
            },
        }
    }

    /// The step of the plan holding at `t`, as the controllers count it.
    fn step(&self, t: f64) -> Option<usize> {
        let k = ((t - self.times.start) / self.times.dt + 1e-6).floor();
        (k >= 0.0).then_some(k as usize)
    }

    /// A joint state at plant time `t`.
    pub fn joint_state(&mut self, t: f64, theta: f64, theta_dot: f64) {
        let Some(k) = self.step(t) else { return };
        let (ts, te, n) = self.steps;
        let s = &mut self.score;
        if k >= te && theta_dot.abs() >= REST_SPEED {
            self.last_moving = Some(k);
        }
        if (ts..te).contains(&k) {
            if let Some(r) = self.reference.get(k) {
                let e = theta - r;
                self.sum2 += e * e;
                s.max_abs_error = s.max_abs_error.max(e.abs());
                s.samples += 1;
            }
            s.final_theta = theta;
            s.final_theta_dot = theta_dot;
        }
        if (te..n).contains(&k) {
            s.plan_end_theta = theta;
            s.plan_end_theta_dot = theta_dot;
        }
        if k >= n {
            if te == n && s.after_seconds == 0.0 {
                // No controlled end: the plan ends with the task.
                s.plan_end_theta = s.final_theta;
                s.plan_end_theta_dot = s.final_theta_dot;
            }
            s.after_seconds = t - self.times.end;
            s.after_max_speed = s.after_max_speed.max(theta_dot.abs());
            s.after_max_drift = s.after_max_drift.max((theta - s.plan_end_theta).abs());
        }
    }

    /// A motor command at plant time `t`.
    pub fn motor(&mut self, t: f64, torque: f64) {
        let Some(k) = self.step(t) else { return };
        let (ts, te, n) = self.steps;
        let s = &mut self.score;
        if k < ts {
            s.lead_in_max_motor = s.lead_in_max_motor.max(torque.abs());
        } else if k < te {
            s.task_max_motor = s.task_max_motor.max(torque.abs());
            self.motor_sum += torque.abs();
        } else if k < n {
            s.end_max_motor = s.end_max_motor.max(torque.abs());
        }
    }

    /// The load cell's PAM torque at plant time `t`.
    pub fn pam(&mut self, t: f64, torque: f64) {
        let (ts, te, _) = self.steps;
        if self.step(t).is_some_and(|k| (ts..te).contains(&k)) && torque.is_finite() {
            self.pam_sum += torque.max(0.0);
        }
    }

    /// The scores so far.
    pub fn score(&self) -> ExecutionScore {
        let mut s = self.score.clone();
        s.rms_error = if s.samples > 0 {
            (self.sum2 / s.samples as f64).sqrt()
        } else {
            f64::NAN
        };
        let total = self.pam_sum + self.motor_sum;
        s.pam_share = if total > 0.0 {
            self.pam_sum / total
        } else {
            0.0
        };
        let (_, te, _) = self.steps;
        s.rest_after = self
            .last_moving
            .map_or(0.0, |k| (k + 1).saturating_sub(te) as f64 * self.times.dt);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_are_scored_apart() {
        let dt = 0.01;
        let times = PhaseTimes {
            start: 1.0,
            tracking_start: 2.0,
            tracking_end: 3.0,
            end: 4.0,
            dt,
        };
        let reference = vec![0.5; 300];
        let mut s = Scorer::new(times, reference);
        for k in 0..400 {
            let t = 1.0 + k as f64 * dt;
            // Off by 0.1 in the lead-in, by 0.02 in the task; moving until t = 3.5.
            let theta = if t < 2.0 { 0.4 } else { 0.52 };
            let rate = if t < 3.5 { 1.0 } else { 0.0 };
            s.joint_state(t, theta, rate);
            s.motor(
                t,
                if t < 2.0 {
                    25.0
                } else if t < 3.0 {
                    -100.0
                } else {
                    10.0
                },
            );
            s.pam(t, 100.0);
        }
        for k in 0..100 {
            s.joint_state(4.0 + k as f64 * dt, 0.53, 0.01);
        }
        let r = s.score();
        assert_eq!(r.samples, 100);
        assert!((r.rms_error - 0.02).abs() < 1e-12 && (r.max_abs_error - 0.02).abs() < 1e-12);
        assert_eq!(
            (r.lead_in_max_motor, r.task_max_motor, r.end_max_motor),
            (25.0, 100.0, 10.0)
        );
        assert!((r.pam_share - 0.5).abs() < 1e-12);
        assert!((r.rest_after - 0.5).abs() < 1e-9, "{}", r.rest_after);
        assert!((r.after_max_drift - 0.01).abs() < 1e-12);
        assert!((r.after_seconds - 0.99).abs() < 1e-9);
        assert_eq!((r.lead_in_seconds, r.end_seconds), (1.0, 1.0));
    }
}
