//! Which plan the controllers follow when a new one comes while another runs: the new plan
//! takes over at its own start, and until then the running one goes on. This is how a
//! cancel's controlled end, a preempting goal, or a re-plan replaces a plan without a gap
//! (before its start a plan has no step, and a controller without a step goes safe).

use super::PlannedTrajectory;

/// The plan being followed, and the one that replaces it at its start.
#[derive(Debug, Clone, Default)]
pub struct PlanFollower {
    current: Option<PlannedTrajectory>,
    pending: Option<PlannedTrajectory>,
}

/// What [`PlanFollower::advance`] did at a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Switch {
    /// The same plan (or none) as before.
    None,
    /// The pending plan with this id took over.
    To(u64),
    /// The plan with this id ended and nothing follows.
    Finished(u64),
}

impl PlanFollower {
    pub fn new() -> Self {
        Self::default()
    }

    /// A new plan. With nothing running it is followed from now (it has no step before its
    /// start); otherwise it waits for its start, replacing any plan that waited before it.
    /// Returns whether it waits.
    pub fn offer(&mut self, plan: PlannedTrajectory) -> bool {
        if self.current.is_none() {
            self.current = Some(plan);
            false
        } else {
            self.pending = Some(plan);
            true
        }
    }

    /// At plant time `t`: the pending plan takes over once its start has come, and a plan
    /// that has finished is dropped.
    pub fn advance(&mut self, t: f64) -> Switch {
        if self.pending.as_ref().is_some_and(|p| t >= p.start) {
            self.current = self.pending.take();
            return Switch::To(self.current.as_ref().map_or(0, |p| p.plan_id));
        }
        if self.current.as_ref().is_some_and(|p| p.finished(t)) {
            let id = self.current.take().map_or(0, |p| p.plan_id);
            // A pending plan whose start has not come waits with nothing to follow: from now
            // it is the one (without a step until its start), as if offered now.
            self.current = self.pending.take();
            return Switch::Finished(id);
        }
        Switch::None
    }

    /// The plan being followed.
    pub fn current(&self) -> Option<&PlannedTrajectory> {
        self.current.as_ref()
    }

    /// The plan waiting for its start.
    pub fn pending(&self) -> Option<&PlannedTrajectory> {
        self.pending.as_ref()
    }

    /// Forgets both.
    pub fn clear(&mut self) {
        self.current = None;
        self.pending = None;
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
