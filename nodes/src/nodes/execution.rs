//! One execution as the planner's `~/execute_task` action follows it: the plan and its
//! scorer, the controlled end that replaced it after a cancel, stop or preemption, and the
//! feedback and result built from them (docs/model.md §13).

use crate::report::execution_score::{ExecutionScore, PhaseTimes, Scorer};
use pe_hybrid::control::PlannedTrajectory;
use pe_hybrid::phases::Phase;
use pe_hybrid::rest::RestDetector;

/// An execution is complete once, after its last plan's steps, the arm is at rest within
/// this of that plan's last angle (held there, or lowered and hanging) [rad].
pub const SETTLED_WITHIN: f64 = 0.1;

/// ... and it is aborted if that has not happened this long after those steps [s].
pub const SETTLE_TIMEOUT: f64 = 5.0;
use pe_hybrid_msgs::{
    EndReason, ExecuteTaskFeedback, ExecuteTaskResult, ExecutionPhase, HybridTrajectory,
};

/// The scorer's RMS is NaN before the first scored sample; the messages carry 0 then.
fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        0.0
    }
}

/// What the solve of the goal's plan reported.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SolveReport {
    pub cost: f64,
    pub iterations: u32,
    pub solve_time: f64,
    pub n_steps: u32,
    pub message: String,
}

/// The controlled end that took over.
#[derive(Debug, Clone)]
struct Ending {
    /// Its plan, or `None` when the running plan was already ending at rest.
    plan: Option<PlannedTrajectory>,
    reason: EndReason,
    /// Plant time the execution was cut short.
    at: f64,
}

/// An execution being followed.
#[derive(Debug, Clone)]
pub struct Execution {
    pub plan: PlannedTrajectory,
    reference: Vec<f64>,
    scorer: Scorer,
    report: SolveReport,
    ending: Option<Ending>,
    /// The latest joint state: (t, theta).
    last: Option<(f64, f64)>,
    /// The recent angles: whether the arm has come to rest.
    rest: RestDetector,
}

impl Execution {
    /// Follows `plan`, published as `msg`.
    pub fn new(plan: PlannedTrajectory, msg: &HybridTrajectory, report: SolveReport) -> Self {
        Self {
            scorer: Scorer::new(PhaseTimes::of(msg), msg.theta_ref.clone()),
            reference: msg.theta_ref.clone(),
            plan,
            report,
            ending: None,
            last: None,
            rest: RestDetector::default(),
        }
    }

    /// Adds `text` to what the result's message says of the execution.
    pub fn note(&mut self, text: &str) {
        self.report.message = format!("{}; {text}", self.report.message);
    }

    pub fn plan_id(&self) -> u64 {
        self.plan.plan_id
    }

    /// Whether it has been cut short already.
    pub fn ending(&self) -> Option<EndReason> {
        self.ending.as_ref().map(|e| e.reason)
    }

    /// Cut short at plant time `at` for `reason` ; `stop` is the plan
    /// of the controlled end (`None`: the running plan ends at rest by itself).
    pub fn cut(&mut self, reason: EndReason, at: f64, stop: Option<PlannedTrajectory>) {
        self.ending = Some(Ending {
            plan: stop,
            reason,
            at,
        });
    }

    /// A joint state.
    pub fn joint_state(&mut self, t: f64, theta: f64, theta_dot: f64) {
        // The task is scored until it was cut short, not through the end that replaced it.
        if self.ending.as_ref().is_none_or(|e| t < e.at) {
            self.scorer.joint_state(t, theta, theta_dot);
        }
        self.last = Some((t, theta));
        self.rest.push(t, theta);
    }

    /// A motor command of this plan (or of its controlled end) at `t`.
    pub fn motor(&mut self, plan_id: u64, t: f64, torque: f64) {
        if plan_id == self.plan.plan_id && self.ending.as_ref().is_none_or(|e| t < e.at) {
            self.scorer.motor(t, torque);
        }
    }

    /// The load cell's PAM torque at `t`.
    pub fn pam(&mut self, t: f64, torque: f64) {
        if self.ending.as_ref().is_none_or(|e| t < e.at) {
            self.scorer.pam(t, torque);
        }
    }

    /// The plan that decides the end: the controlled end's, or the goal's.
    fn last_plan(&self) -> &PlannedTrajectory {
        self.ending
            .as_ref()
            .and_then(|e| e.plan.as_ref())
            .unwrap_or(&self.plan)
    }

    /// Whether its plans are over at plant time `t`: the last plan's steps are behind (a
    /// plan that holds its end is over at its last step too).
    pub fn over(&self, t: f64) -> bool {
        t >= self.last_plan().end()
    }

    /// Whether it is complete at `t`: its plans over, and the arm at rest within
    /// [`SETTLED_WITHIN`] of the last plan's last angle (held there, or hanging at rest).
    pub fn settled(&self, t: f64) -> bool {
        let last = self.last_plan().states.last().map(|x| x[0]);
        self.over(t) && last.is_some_and(|a| self.rest.at_rest_near(a, SETTLED_WITHIN))
    }

    /// Why it cannot complete, once [`SETTLE_TIMEOUT`] has passed after its plans without
    /// the arm settling: where the arm is against where the plan left it.
    pub fn unsettled(&self, t: f64) -> Option<String> {
        let end = self.last_plan().end();
        if t < end + SETTLE_TIMEOUT || self.settled(t) {
            return None;
        }
        let planned = self.last_plan().states.last().map_or(f64::NAN, |x| x[0]);
        let at = self.rest.latest().unwrap_or(f64::NAN);
        Some(format!(
            "the arm did not come to rest within {SETTLED_WITHIN} rad of {planned:.3} rad, where              the plan left it, in the {SETTLE_TIMEOUT} s after its end: it is at {at:.3} rad{}",
            if self.rest.at_rest() { ", at rest" } else { ", moving" }
        ))
    }

    /// The feedback now.
    pub fn feedback(&self) -> ExecuteTaskFeedback {
        let Some((t, theta)) = self.last else {
            return ExecuteTaskFeedback {
                phase: ExecutionPhase::LeadIn.into(),
                plan_id: self.plan.plan_id,
                ..Default::default()
            };
        };
        // Until the cut the goal's plan is followed, after it the end's.
        let stopping = self.ending.as_ref().is_some_and(|e| t >= e.at);
        let plan = if stopping {
            self.last_plan()
        } else {
            &self.plan
        };
        let (phase, theta_ref, progress) = match plan.step_at(t) {
            _ if self.over(t) => (
                if self.settled(t) {
                    ExecutionPhase::Done
                } else {
                    ExecutionPhase::Settling
                },
                self.last_plan().states.last().map_or(theta, |x| x[0]),
                1.0,
            ),
            None => (ExecutionPhase::LeadIn, theta, 0.0),
            Some(s) => {
                let name = if stopping {
                    ExecutionPhase::Stopping
                } else {
                    match s.phase {
                        Phase::LeadIn => ExecutionPhase::LeadIn,
                        Phase::Tracking => ExecutionPhase::Tracking,
                        Phase::End => ExecutionPhase::End,
                        Phase::Hold => ExecutionPhase::Hold,
                    }
                };
                let r = if std::ptr::eq(plan, &self.plan) {
                    self.reference.get(s.index).copied().unwrap_or(s.state[0])
                } else {
                    s.state[0]
                };
                (name, r, (s.index + 1) as f64 / plan.len().max(1) as f64)
            }
        };
        let score = self.scorer.score();
        ExecuteTaskFeedback {
            phase: phase.into(),
            progress,
            time: t,
            theta,
            theta_ref,
            tracking_error: theta - theta_ref,
            rms_error: finite_or_zero(score.rms_error),
            pam_share: score.pam_share,
            plan_id: plan.plan_id,
        }
    }

    /// The scores so far.
    pub fn score(&self) -> ExecutionScore {
        self.scorer.score()
    }

    /// The result: completed, or why and how it ended.
    pub fn result(&self) -> ExecuteTaskResult {
        let s = self.scorer.score();
        let (success, reason, stop_plan_id) = match &self.ending {
            None => (true, EndReason::Completed, 0),
            Some(e) => (false, e.reason, e.plan.as_ref().map_or(0, |p| p.plan_id)),
        };
        let message = match &self.ending {
            None => format!("{}; executed to its end", self.report.message),
            Some(e) if e.reason == EndReason::Preempted => format!(
                "{}; preempted at t = {:.3} s: the next goal's plan took over from there",
                self.report.message, e.at
            ),
            Some(e) => format!(
                "{}; {} at t = {:.3} s, then brought to rest by {}",
                self.report.message,
                e.reason,
                e.at,
                match &e.plan {
                    Some(p) => format!("plan {}", p.plan_id),
                    None => "its own controlled end".into(),
                }
            ),
        };
        ExecuteTaskResult {
            success,
            end_reason: reason.into(),
            message,
            plan_id: self.plan.plan_id,
            stop_plan_id,
            cost: self.report.cost,
            iterations: self.report.iterations,
            solve_time: self.report.solve_time,
            n_steps: self.report.n_steps,
            samples: s.samples as u32,
            rms_error: finite_or_zero(s.rms_error),
            max_abs_error: s.max_abs_error,
            pam_share: s.pam_share,
            final_theta: s.final_theta,
            final_theta_dot: s.final_theta_dot,
            lead_in_max_motor: s.lead_in_max_motor,
            task_max_motor: s.task_max_motor,
            end_max_motor: s.end_max_motor,
            rest_after: s.rest_after,
        }
    }

    /// A result for a goal that ended before any plan ran (a failed solve, a lost arm).
    pub fn aborted(message: String) -> ExecuteTaskResult {
        ExecuteTaskResult {
            success: false,
            end_reason: EndReason::Aborted.into(),
            message,
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pe_hybrid::model::{Control, State};
    use pe_hybrid::phases::PhaseSpan;
    use pe_hybrid_msgs::Header;

    fn plan(id: u64, start: f64, n: usize) -> (PlannedTrajectory, HybridTrajectory) {
        let dt = 0.01;
        let mut p = PlannedTrajectory::task_only(
            id,
            start,
            dt,
            vec![State::new(0.5, 0.0, 0.0); n],
            vec![Control::zeros(); n],
            vec![nalgebra::Matrix2x3::zeros(); n],
        );
        p.span = PhaseSpan {
            tracking_start: 10,
            tracking_end: n - 10,
            hold_at_end: false,
        };
        let v = vec![0.0; n];
        let msg = HybridTrajectory {
            header: Header::at(crate::ros::time::to_time(start)),
            plan_id: id,
            dt,
            t: (0..n).map(|k| k as f64 * dt).collect(),
            theta: vec![0.5; n],
            theta_dot: v.clone(),
            tau_pam: v.clone(),
            u_pam: v.clone(),
            tau_motor: v.clone(),
            theta_ref: vec![0.5; n],
            theta_dot_ref: v,
            feedback_gains: vec![0.0; 6 * n],
            tracking_start: 10,
            tracking_end: (n - 10) as u32,
            gentle_motor_limit: 0.0,
            hold_at_end: false,
        };
        (p, msg)
    }

    #[test]
    fn feedback_follows_the_phases_and_a_cut_is_scored_only_before_it() {
        let (p, msg) = plan(7, 1.0, 100);
        let mut e = Execution::new(p, &msg, SolveReport::default());
        e.joint_state(1.05, 0.4, 0.0);
        assert_eq!(e.feedback().phase, "lead_in");
        e.joint_state(1.2, 0.52, 0.0);
        let f = e.feedback();
        assert_eq!(f.phase, "tracking");
        assert!((f.tracking_error - 0.02).abs() < 1e-12 && f.plan_id == 7);
        assert!((f.progress - 0.21).abs() < 1e-9, "{}", f.progress);
        // Canceled at 1.5: a 2 s controlled end takes over.
        let (stop, _) = plan(8, 1.5, 200);
        e.cut(EndReason::Canceled, 1.5, Some(stop));
        e.joint_state(1.6, 3.0, 0.0);
        let f = e.feedback();
        assert_eq!((f.phase.as_str(), f.plan_id), ("stopping", 8));
        assert!(!e.over(3.4) && e.over(3.5));
        let r = e.result();
        assert!(!r.success);
        assert_eq!(
            (r.end_reason.as_str(), r.plan_id, r.stop_plan_id),
            ("canceled", 7, 8)
        );
        // The sample at 1.6 (after the cut) is not in the task's score.
        assert!(
            (r.max_abs_error - 0.02).abs() < 1e-12,
            "{}",
            r.max_abs_error
        );
        assert!(r.message.contains("canceled") && r.message.contains("plan 8"));
    }

    #[test]
    fn an_execution_run_to_its_end_succeeds_once_the_arm_is_at_rest() {
        let (p, msg) = plan(3, 0.0, 50);
        let mut e = Execution::new(p, &msg, SolveReport::default());
        e.joint_state(0.5, 0.5, 0.0);
        assert!(e.over(0.5) && !e.settled(0.5));
        assert_eq!(e.feedback().phase, "settling");
        // At rest where the plan left it (0.5 rad) for the whole window.
        for k in 0..150 {
            e.joint_state(0.5 + k as f64 * 0.004, 0.5, 0.0);
        }
        assert!(e.settled(1.1));
        assert_eq!(e.feedback().phase, "done");
        let r = e.result();
        assert!(r.success && r.end_reason == "completed" && r.stop_plan_id == 0);
    }

    #[test]
    fn an_arm_that_does_not_settle_where_the_plan_left_it_is_named() {
        let (p, msg) = plan(3, 0.0, 50);
        let mut e = Execution::new(p, &msg, SolveReport::default());
        // Falling from 0.5 rad after the plan, as an arm nobody holds.
        for k in 0..2000 {
            let t = 0.5 + k as f64 * 0.004;
            e.joint_state(t, 0.5 * (3.0 * t).cos(), 0.0);
        }
        assert!(!e.settled(8.5));
        assert!(e.unsettled(5.4).is_none(), "not before the timeout");
        let why = e.unsettled(8.5).unwrap();
        assert!(
            why.contains("did not come to rest") && why.contains("moving"),
            "{why}"
        );
    }
}
