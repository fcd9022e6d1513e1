//! Which plan the controllers follow when a new one comes while another runs: the new plan
//! takes over at its own start, and until then the running one goes on. This is how a
//! cancel's controlled end, a preempting goal, or a re-plan replaces a plan without a gap
//! (before its start a plan has no step, and a controller without a step goes safe).

use super::PlannedTrajectory;

/// The plan being followed, and the ones that replace it, each at its start.
#[derive(Debug, Clone, Default)]
pub struct PlanFollower {
    current: Option<PlannedTrajectory>,
    /// Waiting for their starts, in start order.
    pending: Vec<PlannedTrajectory>,
    /// While a receding horizon's policies refine a plan, the plan itself: when a policy runs
    /// out before it (the planner stopped sending them), the plan goes on, to its own
    /// controlled end or hold, never leaving the arm to fall.
    base: Option<PlannedTrajectory>,
}

/// What [`PlanFollower::advance`] did at a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Switch {
    /// The same plan (or none) as before.
    #[default]
    None,
    /// The pending plan with this id took over from another plan (or from none).
    To(u64),
    /// A newer policy of the plan being followed took over (a receding horizon's next
    /// cycle): the controllers go on as they were, their PI integral included.
    Continued(u64),
    /// The plan with this id ended; the next pending one (if any) is current from now,
    /// without a step until its start.
    Finished(u64),
}

impl PlanFollower {
    pub fn new() -> Self {
        Self::default()
    }

    /// A new plan. With nothing running it is followed from now (it has no step before its
    /// start); otherwise it waits for its start. A plan sent later replaces the waiting ones
    /// that start at or after it (they were planned from a state it changes), not the ones
    /// that start before it. Returns whether it waits.
    pub fn offer(&mut self, plan: PlannedTrajectory) -> bool {
        if self.current.is_none() {
            self.current = Some(plan);
            return false;
        }
        self.pending.retain(|p| p.start < plan.start);
        self.pending.push(plan);
        true
    }

    /// At plant time `t`: the last pending plan whose start has come takes over (the ones
    /// before it never run), and a plan that has finished is dropped.
    pub fn advance(&mut self, t: f64) -> Switch {
        if let Some(i) = self.pending.iter().rposition(|p| t >= p.start) {
            let before = self.current.as_ref().map(|p| p.plan_id);
            let id = self.pending[i].plan_id;
            // The earliest of those due with the new one's id: the plan itself, when it and
            // its first policy come due together.
            let mut earliest = None;
            let mut next = None;
            for p in self.pending.drain(..=i) {
                if p.plan_id == id && earliest.is_none() {
                    earliest = Some(p);
                } else {
                    next = Some(p);
                }
            }
            let (next, earliest) = match next.filter(|n| n.plan_id == id) {
                Some(n) => (Some(n), earliest),
                None => (earliest, None),
            };
            let replaced = std::mem::replace(&mut self.current, next);
            return if before == Some(id) {
                // The first policy replaces the plan itself: that is the one to keep.
                if self.base.is_none() {
                    self.base = replaced;
                }
                Switch::Continued(id)
            } else {
                self.base = earliest;
                Switch::To(id)
            };
        }
        if self.current.as_ref().is_some_and(|p| p.finished(t)) {
            let id = self.current.take().map_or(0, |p| p.plan_id);
            if let Some(mut plan) = self
                .base
                .take()
                .filter(|b| b.plan_id == id && !b.finished(t))
            {
                // The plan resumes where the policies left the arm, which it was not planned
                // from: within the gentle limit from here on (its steps as a controlled end).
                plan.span.tracking_start = 0;
                plan.span.tracking_end = 0;
                self.current = Some(plan);
                return Switch::Continued(id);
            }
            if !self.pending.is_empty() {
                self.current = Some(self.pending.remove(0));
            }
            return Switch::Finished(id);
        }
        Switch::None
    }

    /// The plan being followed.
    pub fn current(&self) -> Option<&PlannedTrajectory> {
        self.current.as_ref()
    }

    /// The next plan waiting for its start.
    pub fn pending(&self) -> Option<&PlannedTrajectory> {
        self.pending.first()
    }

    /// Drops the plan being followed (one that ended before it was seen); the next pending
    /// one, if any, is current from now.
    pub fn drop_current(&mut self) {
        self.current = None;
        self.base = None;
        if !self.pending.is_empty() {
            self.current = Some(self.pending.remove(0));
        }
    }

    /// Forgets all of them.
    pub fn clear(&mut self) {
        self.current = None;
        self.pending.clear();
        self.base = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Control, State};
    use nalgebra::Matrix2x3;

    fn plan(id: u64, start: f64, n: usize) -> PlannedTrajectory {
        PlannedTrajectory::task_only(
            id,
            start,
            0.01,
            vec![State::zeros(); n],
            vec![Control::zeros(); n],
            vec![Matrix2x3::zeros(); n],
        )
    }

    #[test]
    fn a_newer_policy_of_the_same_plan_continues_it() {
        let mut f = PlanFollower::new();
        f.offer(plan(1, 0.0, 100));
        f.offer(plan(1, 0.2, 100));
        assert_eq!(f.advance(0.1), Switch::None);
        assert_eq!(f.advance(0.2), Switch::Continued(1));
        assert_eq!(f.current().unwrap().start, 0.2);
        f.offer(plan(2, 0.4, 100));
        assert_eq!(f.advance(0.4), Switch::To(2));
    }

    #[test]
    fn a_policy_that_runs_out_gives_way_to_the_plan_it_refines() {
        let mut f = PlanFollower::new();
        f.offer(plan(1, 0.0, 1000)); // 10 s
        f.offer(plan(1, 0.2, 100)); // a policy of 1 s
        assert_eq!(f.advance(0.2), Switch::Continued(1));
        f.offer(plan(1, 0.3, 100));
        assert_eq!(f.advance(0.3), Switch::Continued(1));
        // No policy since: at 1.3 the last one has run out, and the plan goes on.
        assert_eq!(f.advance(1.3), Switch::Continued(1));
        let c = f.current().unwrap();
        assert_eq!((c.start, c.len()), (0.0, 1000));
        assert!(c.step_at(1.3).is_some());
        // Within the gentle limit, as a controlled end.
        let s = f.current().unwrap().step_at(1.3).unwrap();
        assert_eq!(s.phase, crate::phases::Phase::End);
        // At the plan's own end it finishes.
        assert_eq!(f.advance(10.0), Switch::Finished(1));
        // The plan and its first policy due at once: the plan is kept under the policy.
        let mut f = PlanFollower::new();
        f.offer(plan(9, 0.0, 10));
        f.offer(plan(1, 0.5, 1000));
        f.offer(plan(1, 0.51, 50));
        assert_eq!(f.advance(0.6), Switch::To(1));
        assert_eq!(f.current().unwrap().len(), 50);
        assert_eq!(f.advance(1.01), Switch::Continued(1));
        assert_eq!(f.current().unwrap().len(), 1000);
        // Another plan's policies do not fall back on an older plan.
        let mut f = PlanFollower::new();
        f.offer(plan(1, 0.0, 1000));
        f.offer(plan(2, 0.5, 1000));
        assert_eq!(f.advance(0.5), Switch::To(2));
        f.offer(plan(2, 0.6, 10));
        assert_eq!(f.advance(0.6), Switch::Continued(2));
        assert_eq!(f.advance(0.7), Switch::Continued(2));
        assert_eq!(f.current().unwrap().len(), 1000);
    }

    #[test]
    fn a_new_plan_takes_over_at_its_start_not_before() {
        let mut f = PlanFollower::new();
        assert!(!f.offer(plan(1, 0.0, 100)));
        assert_eq!(f.advance(0.5), Switch::None);
        assert!(f.offer(plan(2, 0.7, 100)));
        // Until 0.7 plan 1 still has a step to give.
        assert_eq!(f.advance(0.69), Switch::None);
        assert_eq!(f.current().unwrap().plan_id, 1);
        assert!(f.current().unwrap().step_at(0.69).is_some());
        assert_eq!(f.advance(0.7), Switch::To(2));
        assert_eq!(f.current().unwrap().plan_id, 2);
        assert_eq!(f.advance(1.7), Switch::Finished(2));
        assert!(f.current().is_none());
    }

    #[test]
    fn a_later_plan_starting_later_waits_behind_an_earlier_one() {
        let mut f = PlanFollower::new();
        f.offer(plan(1, 0.0, 1000));
        // A cancel's end at 1.0, then a preempting goal's plan at 2.0: both run, in turn.
        f.offer(plan(2, 1.0, 1000));
        f.offer(plan(3, 2.0, 1000));
        assert_eq!(f.advance(0.5), Switch::None);
        assert_eq!(f.advance(1.0), Switch::To(2));
        assert_eq!(f.advance(2.0), Switch::To(3));
        // Both due at once (a late joint state): the last due one takes over.
        let mut f = PlanFollower::new();
        f.offer(plan(1, 0.0, 1000));
        f.offer(plan(2, 1.0, 1000));
        f.offer(plan(3, 2.0, 1000));
        assert_eq!(f.advance(2.5), Switch::To(3));
        assert!(f.pending().is_none());
        // A plan that ended before it was seen is dropped; the waiting one stays.
        let mut f = PlanFollower::new();
        f.offer(plan(1, 0.0, 10));
        f.offer(plan(2, 5.0, 10));
        f.drop_current();
        assert_eq!(f.current().unwrap().plan_id, 2);
    }

    #[test]
    fn a_later_offer_replaces_a_waiting_one_and_waits_even_past_an_ending_plan() {
        let mut f = PlanFollower::new();
        f.offer(plan(1, 0.0, 10));
        f.offer(plan(2, 5.0, 10));
        f.offer(plan(3, 2.0, 10));
        assert_eq!(f.pending().unwrap().plan_id, 3);
        // Plan 1 ends at 0.1: plan 3 becomes current, without a step until 2.0.
        assert_eq!(f.advance(0.1), Switch::Finished(1));
        assert_eq!(f.current().unwrap().plan_id, 3);
        assert!(f.current().unwrap().step_at(1.0).is_none());
        assert_eq!(f.advance(2.0), Switch::None);
        f.clear();
        assert!(f.current().is_none() && f.pending().is_none());
    }
}
