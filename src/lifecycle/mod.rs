//! The managed-node (lifecycle) state machine of ROS 2 (design article "Managed nodes"), as
//! `rcl_lifecycle`'s default state machine defines it and `rclcpp_lifecycle` drives it: the
//! states, the transitions with their `lifecycle_msgs` ids and labels, and the rules for
//! starting and finishing a transition. Pure logic: the node side (`nodes/src/ros/lifecycle.rs`)
//! serves it over `lifecycle_msgs` services and publishes its transition events.
//!
//! A transition is two steps, as in rclcpp: [`Lifecycle::begin`] moves a primary state into a
//! transition state (`configure`: unconfigured -> configuring) and hands back a [`Pending`];
//! the node runs its callback (`on_configure`); [`Lifecycle::finish`] takes the callback's
//! [`CallbackResult`] through the matching result transition (`transition_success`,
//! `transition_failure` or `transition_error`). An error goes to errorprocessing, whose
//! `on_error` (success unless the node says otherwise) leads to unconfigured, or to finalized
//! when it fails.
//!
//! ```
//! use pe_hybrid::lifecycle::*;
//! let mut lc = Lifecycle::new();
//! let p = lc.begin(TransitionRequest::Label("configure")).unwrap();
//! assert_eq!(lc.state(), State::Configuring);
//! assert_eq!(lc.finish(p, CallbackResult::Success).state, PrimaryState::Inactive);
//! let p = lc.begin(TransitionRequest::Id(Transition::Activate.id())).unwrap();
//! assert_eq!(lc.finish(p, CallbackResult::Failure).state, PrimaryState::Inactive);
//! ```

mod graph;

pub use graph::{PrimaryState, State, Transition, TransitionDescription, GRAPH};
use std::fmt;

/// What a node's transition callback (`on_configure`, `on_activate`, ..., `on_error`)
/// returned, as rclcpp's `CallbackReturn`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CallbackResult {
    Success,
    Failure,
    Error,
}

impl CallbackResult {
    /// The label of the result transition it takes.
    pub const fn label(self) -> &'static str {
        match self {
            CallbackResult::Success => "transition_success",
            CallbackResult::Failure => "transition_failure",
            CallbackResult::Error => "transition_error",
        }
    }
}

/// A requested transition, as a `lifecycle_msgs/srv/ChangeState` request names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TransitionRequest<'a> {
    Id(u8),
    Label(&'a str),
}

impl<'a> TransitionRequest<'a> {
    /// From a `lifecycle_msgs/msg/Transition`: a non-empty label takes precedence over the
    /// id, as in rclcpp (`ros2 service call` leaves the id 0 when given only a label).
    pub fn from_msg(id: u8, label: &'a str) -> Self {
        if label.is_empty() {
            TransitionRequest::Id(id)
        } else {
            TransitionRequest::Label(label)
        }
    }
}

impl From<Transition> for TransitionRequest<'static> {
    fn from(t: Transition) -> Self {
        TransitionRequest::Id(t.id())
    }
}

impl fmt::Display for TransitionRequest<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TransitionRequest::Id(id) => write!(f, "transition id {id}"),
            TransitionRequest::Label(l) => write!(f, "transition `{l}`"),
        }
    }
}

/// Why a transition cannot start.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LifecycleError {
    #[error("a transition is in progress (state {state})")]
    InTransition { state: State },
    #[error("no transition labelled `{label}` from state {state} (available: {})", list(*.state))]
    UnknownLabel { label: String, state: State },
    #[error("transition id {id} is not available from state {state} (available: {})", list(*.state))]
    NotAvailable { id: u8, state: State },
    #[error("the node is {state}, not active")]
    NotActive { state: State },
}

fn list(state: State) -> String {
    let names: Vec<String> = state
        .available_transitions()
        .iter()
        .map(|d| d.transition.to_string())
        .collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

/// A transition that has begun: the machine is in its transition state until
/// [`Lifecycle::finish`] takes this back with the callback's result.
#[derive(Debug, PartialEq, Eq)]
#[must_use = "a begun transition must be finished"]
pub struct Pending {
    step: &'static TransitionDescription,
}

impl Pending {
    /// The requested (public) transition.
    pub fn transition(&self) -> Transition {
        self.step.transition
    }

    /// The primary state it started from.
    pub fn start(&self) -> PrimaryState {
        self.step
            .start
            .primary()
            .expect("begins from a primary state")
    }

    /// The transition state the machine is in meanwhile (configuring, activating, ...).
    pub fn intermediate(&self) -> State {
        self.step.goal
    }

    /// The primary state it reaches when the callback succeeds.
    pub fn goal(&self) -> PrimaryState {
        result_step(self.step.goal, CallbackResult::Success)
            .goal
            .primary()
            .expect("a success ends in a primary state")
    }

    /// The first step, start -> transition state (the first transition event).
    pub fn step(&self) -> &'static TransitionDescription {
        self.step
    }
}

/// The transitions taken, in order, that were not yet reported (at most three).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Steps {
    steps: [Option<&'static TransitionDescription>; 3],
}

impl Steps {
    fn push(&mut self, d: &'static TransitionDescription) {
        let free = self.steps.iter_mut().find(|s| s.is_none());
        *free.expect("at most three steps") = Some(d);
    }

    pub fn iter(&self) -> impl Iterator<Item = &'static TransitionDescription> + '_ {
        self.steps.iter().flatten().copied()
    }

    pub fn len(&self) -> usize {
        self.iter().count()
    }

    pub fn is_empty(&self) -> bool {
        self.steps[0].is_none()
    }
}

/// The end of a transition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Finished {
    /// The primary state the machine rests in now.
    pub state: PrimaryState,
    /// Whether the transition's callback succeeded (the `ChangeState` answer, as rclcpp gives
    /// it).
    pub success: bool,
    /// The steps taken since the last report: the result transition, and the one out of
    /// errorprocessing after an error.
    pub steps: Steps,
}

/// The result transition `outcome` takes from the transition state `from`.
fn result_step(from: State, outcome: CallbackResult) -> &'static TransitionDescription {
    from.available_transitions()
        .iter()
        .find(|d| d.transition.label() == outcome.label())
        .expect("every transition state has the three result transitions")
}

/// One node's lifecycle state machine. Starts unconfigured.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Lifecycle {
    state: State,
}

impl Default for Lifecycle {
    fn default() -> Self {
        Self::new()
    }
}

impl Lifecycle {
    pub const fn new() -> Self {
        Self {
            state: State::Unconfigured,
        }
    }

    /// The current state: a primary state, or a transition state while a transition is
    /// pending.
    pub fn state(&self) -> State {
        self.state
    }

    /// The primary state, if no transition is pending.
    pub fn primary(&self) -> Option<PrimaryState> {
        self.state.primary()
    }

    pub fn is_active(&self) -> bool {
        self.state == State::Active
    }

    /// The transitions available now (`get_available_transitions`).
    pub fn available_transitions(&self) -> &'static [TransitionDescription] {
        self.state.available_transitions()
    }

    /// Starts a transition requested by id or label from the current primary state. Only
    /// the transitions that state offers are accepted (so never a result transition), and
    /// none while another is pending.
    pub fn begin(&mut self, request: TransitionRequest<'_>) -> Result<Pending, LifecycleError> {
        if self.state.primary().is_none() {
            return Err(LifecycleError::InTransition { state: self.state });
        }
        let offered = self.state.available_transitions();
        let step = match request {
            TransitionRequest::Label(label) => offered
                .iter()
                .find(|d| d.transition.label() == label)
                .ok_or_else(|| LifecycleError::UnknownLabel {
                    label: label.to_string(),
                    state: self.state,
                })?,
            TransitionRequest::Id(id) => offered.iter().find(|d| d.transition.id() == id).ok_or(
                LifecycleError::NotAvailable {
                    id,
                    state: self.state,
                },
            )?,
        };
        self.state = step.goal;
        Ok(Pending { step })
    }

    /// Finishes a pending transition with its callback's result: success reaches the goal,
    /// failure returns to the start state (shutdown: finalized either way), error goes
    /// through errorprocessing, whose `on_error` is taken to succeed (rclcpp's default), to
    /// unconfigured.
    pub fn finish(&mut self, pending: Pending, outcome: CallbackResult) -> Finished {
        self.finish_with_on_error(pending, outcome, CallbackResult::Success)
    }

    /// [`Self::finish`] for a node with its own `on_error`: its result `on_error` decides
    /// where errorprocessing leads (success: unconfigured; failure or error: finalized).
    pub fn finish_with_on_error(
        &mut self,
        pending: Pending,
        outcome: CallbackResult,
        on_error: CallbackResult,
    ) -> Finished {
        debug_assert_eq!(
            self.state,
            pending.intermediate(),
            "a Pending of this machine"
        );
        let mut steps = Steps::default();
        let first = result_step(pending.intermediate(), outcome);
        steps.push(first);
        let mut end = first.goal;
        if end == State::ErrorProcessing {
            let second = result_step(end, on_error);
            steps.push(second);
            end = second.goal;
        }
        self.state = end;
        Finished {
            state: end
                .primary()
                .expect("result transitions end in a primary state"),
            success: outcome == CallbackResult::Success,
            steps,
        }
    }

    /// The node drops itself out of active on a latched fault: deactivate, taken to
    /// succeed (active -> deactivating -> inactive), as ros2_control deactivates a hardware
    /// component whose read or write asks for it. Both steps are returned for reporting.
    pub fn fail_from_active(&mut self) -> Result<Finished, LifecycleError> {
        if self.state != State::Active {
            return Err(LifecycleError::NotActive { state: self.state });
        }
        let pending = self.begin(Transition::Deactivate.into())?;
        let first = pending.step();
        let mut done = self.finish(pending, CallbackResult::Success);
        let mut steps = Steps::default();
        steps.push(first);
        for s in done.steps.iter() {
            steps.push(s);
        }
        done.steps = steps;
        Ok(done)
    }
}

#[cfg(test)]
mod tests;
