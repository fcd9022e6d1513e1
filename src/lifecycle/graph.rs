//! The graph of rcl_lifecycle's default state machine: the states and transitions with
//! their `lifecycle_msgs` ids and rcl's labels, each state's transitions in rcl's order, and
//! the whole graph in registration order.

use std::fmt;

/// A state of the machine: a primary state, a transition state, or unknown (id 0, never
/// entered; `get_available_states` lists it, as rcl registers it). Ids and labels are
/// `lifecycle_msgs/msg/State`'s and rcl_lifecycle's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum State {
    Unknown = 0,
    Unconfigured = 1,
    Inactive = 2,
    Active = 3,
    Finalized = 4,
    Configuring = 10,
    CleaningUp = 11,
    ShuttingDown = 12,
    Activating = 13,
    Deactivating = 14,
    ErrorProcessing = 15,
}

impl State {
    /// Every state, in the order rcl_lifecycle registers them (the `get_available_states`
    /// answer).
    pub const ALL: [State; 11] = [
        State::Unknown,
        State::Unconfigured,
        State::Inactive,
        State::Active,
        State::Finalized,
        State::Configuring,
        State::CleaningUp,
        State::ShuttingDown,
        State::Activating,
        State::Deactivating,
        State::ErrorProcessing,
    ];

    /// The `lifecycle_msgs/msg/State` id.
    pub const fn id(self) -> u8 {
        self as u8
    }

    /// The label rcl_lifecycle gives it.
    pub const fn label(self) -> &'static str {
        match self {
            State::Unknown => "unknown",
            State::Unconfigured => "unconfigured",
            State::Inactive => "inactive",
            State::Active => "active",
            State::Finalized => "finalized",
            State::Configuring => "configuring",
            State::CleaningUp => "cleaningup",
            State::ShuttingDown => "shuttingdown",
            State::Activating => "activating",
            State::Deactivating => "deactivating",
            State::ErrorProcessing => "errorprocessing",
        }
    }

    /// The state with this id.
    pub fn from_id(id: u8) -> Option<State> {
        State::ALL.into_iter().find(|s| s.id() == id)
    }

    /// The primary state this is, if it is one.
    pub const fn primary(self) -> Option<PrimaryState> {
        match self {
            State::Unconfigured => Some(PrimaryState::Unconfigured),
            State::Inactive => Some(PrimaryState::Inactive),
            State::Active => Some(PrimaryState::Active),
            State::Finalized => Some(PrimaryState::Finalized),
            _ => None,
        }
    }

    /// The transitions that leave this state, in rcl_lifecycle's order (the
    /// `get_available_transitions` answer in this state).
    pub const fn available_transitions(self) -> &'static [TransitionDescription] {
        match self {
            State::Unknown | State::Finalized => &[],
            State::Unconfigured => &FROM_UNCONFIGURED,
            State::Inactive => &FROM_INACTIVE,
            State::Active => &FROM_ACTIVE,
            State::Configuring => &FROM_CONFIGURING,
            State::CleaningUp => &FROM_CLEANINGUP,
            State::ShuttingDown => &FROM_SHUTTINGDOWN,
            State::Activating => &FROM_ACTIVATING,
            State::Deactivating => &FROM_DEACTIVATING,
            State::ErrorProcessing => &FROM_ERRORPROCESSING,
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

/// The four primary states: the ones a node rests in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum PrimaryState {
    Unconfigured = 1,
    Inactive = 2,
    Active = 3,
    Finalized = 4,
}

impl PrimaryState {
    pub const fn state(self) -> State {
        match self {
            PrimaryState::Unconfigured => State::Unconfigured,
            PrimaryState::Inactive => State::Inactive,
            PrimaryState::Active => State::Active,
            PrimaryState::Finalized => State::Finalized,
        }
    }

    pub const fn id(self) -> u8 {
        self as u8
    }

    pub const fn label(self) -> &'static str {
        self.state().label()
    }
}

impl From<PrimaryState> for State {
    fn from(p: PrimaryState) -> State {
        p.state()
    }
}

impl fmt::Display for PrimaryState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.label())
    }
}

/// The transitions rcl_lifecycle registers, with their `lifecycle_msgs/msg/Transition` ids:
/// the public ones (1..=7) a client may request, and the result transitions (10..=62) a
/// callback's outcome takes. (`TRANSITION_CREATE` = 0 and `TRANSITION_DESTROY` = 8 are
/// constants of the message only: no state offers them.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Transition {
    Configure = 1,
    Cleanup = 2,
    Activate = 3,
    Deactivate = 4,
    UnconfiguredShutdown = 5,
    InactiveShutdown = 6,
    ActiveShutdown = 7,
    OnConfigureSuccess = 10,
    OnConfigureFailure = 11,
    OnConfigureError = 12,
    OnCleanupSuccess = 20,
    OnCleanupFailure = 21,
    OnCleanupError = 22,
    OnActivateSuccess = 30,
    OnActivateFailure = 31,
    OnActivateError = 32,
    OnDeactivateSuccess = 40,
    OnDeactivateFailure = 41,
    OnDeactivateError = 42,
    OnShutdownSuccess = 50,
    OnShutdownFailure = 51,
    OnShutdownError = 52,
    OnErrorSuccess = 60,
    OnErrorFailure = 61,
    OnErrorError = 62,
}

impl Transition {
    /// The `lifecycle_msgs/msg/Transition` id.
    pub const fn id(self) -> u8 {
        self as u8
    }

    /// The label rcl_lifecycle gives it: `configure`, `cleanup`, `activate`, `deactivate`,
    /// `shutdown` (all three), and `transition_success` / `_failure` / `_error`.
    pub const fn label(self) -> &'static str {
        use Transition::*;
        match self {
            Configure => "configure",
            Cleanup => "cleanup",
            Activate => "activate",
            Deactivate => "deactivate",
            UnconfiguredShutdown | InactiveShutdown | ActiveShutdown => "shutdown",
            OnConfigureSuccess | OnCleanupSuccess | OnActivateSuccess | OnDeactivateSuccess
            | OnShutdownSuccess | OnErrorSuccess => "transition_success",
            OnConfigureFailure | OnCleanupFailure | OnActivateFailure | OnDeactivateFailure
            | OnShutdownFailure | OnErrorFailure => "transition_failure",
            OnConfigureError | OnCleanupError | OnActivateError | OnDeactivateError
            | OnShutdownError | OnErrorError => "transition_error",
        }
    }

    /// The transition with this id.
    pub fn from_id(id: u8) -> Option<Transition> {
        GRAPH.iter().map(|d| d.transition).find(|t| t.id() == id)
    }

    /// Whether a client may request it (ids 1..=7).
    pub const fn is_public(self) -> bool {
        (self as u8) < 10
    }
}

impl fmt::Display for Transition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.label(), self.id())
    }
}

/// A transition with its start and goal state (`lifecycle_msgs/msg/TransitionDescription`),
/// also what one transition event reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TransitionDescription {
    pub transition: Transition,
    pub start: State,
    pub goal: State,
}

pub(crate) const fn td(transition: Transition, start: State, goal: State) -> TransitionDescription {
    TransitionDescription {
        transition,
        start,
        goal,
    }
}

use State as S;
use Transition as T;

/// The whole graph, in rcl_lifecycle's registration order (the `get_transition_graph`
/// answer).
pub const GRAPH: [TransitionDescription; 25] = [
    td(T::Configure, S::Unconfigured, S::Configuring),
    td(T::OnConfigureSuccess, S::Configuring, S::Inactive),
    td(T::OnConfigureFailure, S::Configuring, S::Unconfigured),
    td(T::OnConfigureError, S::Configuring, S::ErrorProcessing),
    td(T::Cleanup, S::Inactive, S::CleaningUp),
    td(T::OnCleanupSuccess, S::CleaningUp, S::Unconfigured),
    td(T::OnCleanupFailure, S::CleaningUp, S::Inactive),
    td(T::OnCleanupError, S::CleaningUp, S::ErrorProcessing),
    td(T::Activate, S::Inactive, S::Activating),
    td(T::OnActivateSuccess, S::Activating, S::Active),
    td(T::OnActivateFailure, S::Activating, S::Inactive),
    td(T::OnActivateError, S::Activating, S::ErrorProcessing),
    td(T::Deactivate, S::Active, S::Deactivating),
    td(T::OnDeactivateSuccess, S::Deactivating, S::Inactive),
    td(T::OnDeactivateFailure, S::Deactivating, S::Active),
    td(T::OnDeactivateError, S::Deactivating, S::ErrorProcessing),
    td(T::UnconfiguredShutdown, S::Unconfigured, S::ShuttingDown),
    td(T::InactiveShutdown, S::Inactive, S::ShuttingDown),
    td(T::ActiveShutdown, S::Active, S::ShuttingDown),
    td(T::OnShutdownSuccess, S::ShuttingDown, S::Finalized),
    td(T::OnShutdownFailure, S::ShuttingDown, S::Finalized),
    td(T::OnShutdownError, S::ShuttingDown, S::ErrorProcessing),
    td(T::OnErrorSuccess, S::ErrorProcessing, S::Unconfigured),
    td(T::OnErrorFailure, S::ErrorProcessing, S::Finalized),
    td(T::OnErrorError, S::ErrorProcessing, S::Finalized),
];

// Each state's valid transitions, in registration order (rcl appends to the start state's
// list as it registers the graph above).
const FROM_UNCONFIGURED: [TransitionDescription; 2] = [GRAPH[0], GRAPH[16]];
const FROM_INACTIVE: [TransitionDescription; 3] = [GRAPH[4], GRAPH[8], GRAPH[17]];
const FROM_ACTIVE: [TransitionDescription; 2] = [GRAPH[12], GRAPH[18]];
const FROM_CONFIGURING: [TransitionDescription; 3] = [GRAPH[1], GRAPH[2], GRAPH[3]];
const FROM_CLEANINGUP: [TransitionDescription; 3] = [GRAPH[5], GRAPH[6], GRAPH[7]];
const FROM_ACTIVATING: [TransitionDescription; 3] = [GRAPH[9], GRAPH[10], GRAPH[11]];
const FROM_DEACTIVATING: [TransitionDescription; 3] = [GRAPH[13], GRAPH[14], GRAPH[15]];
const FROM_SHUTTINGDOWN: [TransitionDescription; 3] = [GRAPH[19], GRAPH[20], GRAPH[21]];
const FROM_ERRORPROCESSING: [TransitionDescription; 3] = [GRAPH[22], GRAPH[23], GRAPH[24]];
