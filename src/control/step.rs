//! One controller's step, as its node takes it and as [`super::closed_loop`] runs it: the
//! plans that arrive (which to follow, which came too late), the plan that holds at each
//! joint state ([`PlanFollower`]), and the law that turns the step into a command.

use super::{PlanFollower, PlanStep, PlannedTrajectory, Switch};

/// One measured sample of the arm, as a controller gets it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Plant time [s].
    pub t: f64,
    pub theta: f64,
    pub theta_dot: f64,
    /// The load cell's PAM torque of this step (or the one before), if it has arrived.
    pub pam_torque: Option<f64>,
}

/// A controller's law: a command from a sample and the plan's step.
pub trait StepLaw {
    type Output;
    /// A plan of another id takes over (or the one followed ends): state that belongs to a
    /// plan (the PI integral) is forgotten.
    fn restart(&mut self);
    /// The command answering `sample`, with the step of plan `plan_id` holding now, if any.
    fn command(&mut self, sample: &Sample, step: Option<(u64, &PlanStep)>) -> Self::Output;
    /// The command while the inputs cannot be trusted (joint states stale, the suite's
    /// parameters disagreeing, the bridge not applying commands).
    fn safe(&mut self) -> Self::Output;
}

/// What became of an arriving plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Arrival {
    /// A plan of a new id whose end had passed when it arrived (a latched plan from before
    /// this controller started, or one that came too late): not followed, since a plan that
    /// holds its end would pull the arm back to where it left it.
    Ended { plan_id: u64 },
    /// The next policy of the plan followed (receding horizon): it takes over at its start,
    /// the law's state carrying on.
    Policy,
    /// A policy of the plan followed that is not newer than the last: ignored.
    Stale,
    /// A plan of a new id.
    New {
        plan_id: u64,
        steps: usize,
        start: f64,
        /// How long after its start it arrived [s], when it did.
        late_by: Option<f64>,
        /// The plan it takes over from at its start, when one runs.
        waits_for: Option<u64>,
    },
}

/// What a step did to the plans followed before its command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Advance {
    /// A plan taken before any joint state that had ended by the first one: dropped.
    pub dropped_unseen: Option<u64>,
    /// What the follower did at this step's time.
    pub switch: Switch,
}

/// A controller's plan handling and law, with no I/O: the nodes and the offline closed loop
/// both run it.
#[derive(Debug, Clone)]
pub struct ControllerStep<L> {
    law: L,
    follower: PlanFollower,
    last_plan_id: u64,
    /// The start of the newest policy of `last_plan_id` (an MPC sends one a cycle).
    last_policy_start: f64,
    /// A plan taken before any joint state: checked against the first one's time.
    plan_unchecked: bool,
    /// The time of the last sample.
    now: Option<f64>,
}

impl<L: StepLaw> ControllerStep<L> {
    pub fn new(law: L) -> Self {
        Self {
            law,
            follower: PlanFollower::new(),
            last_plan_id: 0,
            last_policy_start: f64::NEG_INFINITY,
            plan_unchecked: false,
            now: None,
        }
    }

    pub fn law(&self) -> &L {
        &self.law
    }

    pub fn law_mut(&mut self) -> &mut L {
        &mut self.law
    }

    /// The plan being followed, if any.
    pub fn current(&self) -> Option<&PlannedTrajectory> {
        self.follower.current()
    }

    /// An executable plan (or policy) as it arrives from the planner.
    pub fn receive(&mut self, plan: PlannedTrajectory) -> Arrival {
        let now = self.now;
        if plan.plan_id == self.last_plan_id {
            if plan.start > self.last_policy_start + 1e-9 {
                self.last_policy_start = plan.start;
                self.follower.offer(plan);
                return Arrival::Policy;
            }
            return Arrival::Stale;
        }
        self.last_plan_id = plan.plan_id;
        if now.is_some_and(|now| now >= plan.end()) {
            return Arrival::Ended {
                plan_id: plan.plan_id,
            };
        }
        self.last_policy_start = plan.start;
        self.plan_unchecked = now.is_none();
        let (plan_id, steps, start) = (plan.plan_id, plan.len(), plan.start);
        let late_by = now.filter(|now| *now > start).map(|now| now - start);
        if self.follower.current().is_none() {
            self.law.restart();
        }
        let waits = self.follower.offer(plan);
        Arrival::New {
            plan_id,
            steps,
            start,
            late_by,
            waits_for: waits
                .then(|| self.follower.current().map(|c| c.plan_id))
                .flatten(),
        }
    }

    /// The plans followed at the sample's time: an unseen plan that has ended is dropped, a
    /// waiting one takes over at its start, a finished one is dropped; the law restarts
    /// whenever another plan becomes current.
    pub fn advance(&mut self, sample: &Sample) -> Advance {
        let t = sample.t;
        self.now = Some(t);
        let mut report = Advance::default();
        if std::mem::take(&mut self.plan_unchecked)
            && self.follower.current().is_some_and(|p| t >= p.end())
        {
            report.dropped_unseen = self.follower.current().map(|p| p.plan_id);
            self.follower.drop_current();
            if self.follower.current().is_some() {
                self.law.restart();
            }
        }
        let switch = self.follower.advance(t);
        if matches!(switch, Switch::To(_) | Switch::Finished(_))
            && self.follower.current().is_some()
        {
            self.law.restart();
        }
        report.switch = switch;
        report
    }

    /// The law's command at the sample, by the plan's step holding now.
    pub fn command(&mut self, sample: &Sample) -> L::Output {
        let step = self
            .follower
            .current()
            .and_then(|p| p.step_at(sample.t).map(|st| (p.plan_id, st)));
        self.law
            .command(sample, step.as_ref().map(|(id, st)| (*id, st)))
    }

    /// One step: [`Self::advance`], then [`Self::command`].
    pub fn step(&mut self, sample: &Sample) -> (L::Output, Advance) {
        let report = self.advance(sample);
        (self.command(sample), report)
    }

    /// The safe command.
    pub fn safe(&mut self) -> L::Output {
        self.law.safe()
    }

    /// Forgets every plan (the bridge stopped applying commands: the arm goes elsewhere
    /// meanwhile, so nothing of before may act once it applies them again).
    pub fn clear(&mut self) -> L::Output {
        self.follower.clear();
        self.law.safe()
    }
}
