//! A managed (lifecycle) node's ROS 2 interface, which ros2-client lacks, built on its
//! services and publishers as rclcpp_lifecycle lays it out:
//!
//! | name | type | |
//! |---|---|---|
//! | `~/change_state` | `lifecycle_msgs/srv/ChangeState` | the node decides ([`LifecycleRequest::ChangeState`]) |
//! | `~/get_state` | `lifecycle_msgs/srv/GetState` | answered here |
//! | `~/get_available_states` | `lifecycle_msgs/srv/GetAvailableStates` | answered here |
//! | `~/get_available_transitions` | `lifecycle_msgs/srv/GetAvailableTransitions` | answered here |
//! | `~/get_transition_graph` | `lifecycle_msgs/srv/GetAvailableTransitions` | answered here |
//! | `~/transition_event` | `lifecycle_msgs/msg/TransitionEvent` | reliable, volatile, depth 10 |
//! | `~/clear_fault` | `std_srvs/srv/Trigger` | the node decides ([`LifecycleRequest::ClearFault`]) |
//!
//! The state machine is the core's [`pe_hybrid::lifecycle::Lifecycle`]; the node owns it
//! through [`LifecycleServer`] and polls [`LifecycleServer::next`] in its `select!` loop. A
//! background task answers the four queries from the current state, so they never wait for
//! the node's loop, and hands the node what only it can decide through a channel. Unlike
//! rcl, which leaves them zero, transition events carry the transition and a timestamp
//! (wall clock, ns since the epoch); one event per step, as rcl publishes them.

use super::params::NodeParams;
use super::{qos, Logger, RosNode};
use pe_hybrid::lifecycle::{
    CallbackResult, Finished, Lifecycle, LifecycleError, Pending, PrimaryState, State, Transition,
    TransitionDescription, TransitionRequest, GRAPH,
};
use pe_hybrid_msgs::lifecycle as msg;
use pe_hybrid_msgs::{trigger_service_type, TriggerRequest, TriggerResponse};
use ros2_client::{Message, Publisher, RmwRequestId, Server};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use tokio::sync::mpsc;

/// What the node has to answer, from [`LifecycleServer::next`].
#[must_use = "the request must be answered"]
#[derive(Debug)]
pub enum LifecycleRequest {
    /// A client asked for a transition and it has begun: the state is now its transition
    /// state (configuring, activating, ...). Run the node's callback for
    /// [`PendingChange::transition`] and answer with
    /// [`LifecycleServer::complete`].
    ChangeState(PendingChange),
    /// `~/clear_fault` was called: answer with [`LifecycleServer::answer_clear_fault`].
    ClearFault(ClearFault),
}

/// A begun transition waiting for the node's callback result.
#[must_use = "complete it with LifecycleServer::complete"]
#[derive(Debug)]
pub struct PendingChange {
    id: RmwRequestId,
    pending: Pending,
}

impl PendingChange {
    /// The transition (configure, activate, ..., one of the three shutdowns).
    pub fn transition(&self) -> Transition {
        self.pending.transition()
    }

    /// The state it started from.
    pub fn start(&self) -> PrimaryState {
        self.pending.start()
    }

    /// The state it reaches if the callback succeeds.
    pub fn goal(&self) -> PrimaryState {
        self.pending.goal()
    }
}

/// A `~/clear_fault` call waiting for the node's answer.
#[must_use = "answer it with LifecycleServer::answer_clear_fault"]
#[derive(Debug)]
pub struct ClearFault {
    id: RmwRequestId,
}

/// What a node's transition callback returns: the result, and a message for the log (why
/// it failed, or what it did). A bare [`CallbackResult`] converts to one with no message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    pub result: CallbackResult,
    pub message: String,
}

impl From<CallbackResult> for Outcome {
    fn from(result: CallbackResult) -> Self {
        Self {
            result,
            message: String::new(),
        }
    }
}

impl From<(CallbackResult, String)> for Outcome {
    fn from((result, message): (CallbackResult, String)) -> Self {
        Self { result, message }
    }
}

/// What the query task passes on to the node.
enum Incoming {
    ChangeState(RmwRequestId, msg::ChangeStateRequest),
    ClearFault(RmwRequestId),
}

/// Requests waiting for the node; past this, a request is refused as busy.
const QUEUE: usize = 8;

type ChangeStateServer = Server<msg::ChangeStateRequest, msg::ChangeStateResponse>;
type TriggerServer = Server<TriggerRequest, TriggerResponse>;

/// A node's lifecycle: its state machine and the services and topic that expose it.
pub struct LifecycleServer {
    machine: Lifecycle,
    /// The current state's id, for the query task.
    shared: Arc<AtomicU8>,
    incoming: mpsc::Receiver<Incoming>,
    change_state: Arc<ChangeStateServer>,
    clear_fault: Arc<TriggerServer>,
    events: Publisher<msg::TransitionEvent>,
    logger: Logger,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for LifecycleServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl LifecycleServer {
    /// Creates the services and the event publisher on `rn` and starts the query task (so
    /// call it inside the tokio runtime). The node starts unconfigured.
    pub fn new<P: NodeParams>(rn: &mut RosNode<P>) -> Result<Self, String> {
        let change_state =
            Arc::new(rn.server("~/change_state", &msg::service_type("ChangeState"))?);
        let clear_fault = Arc::new(rn.server("~/clear_fault", &trigger_service_type())?);
        let queries = Queries {
            get_state: rn.server("~/get_state", &msg::service_type("GetState"))?,
            get_available_states: rn.server(
                "~/get_available_states",
                &msg::service_type("GetAvailableStates"),
            )?,
            get_available_transitions: rn.server(
                "~/get_available_transitions",
                &msg::service_type("GetAvailableTransitions"),
            )?,
            get_transition_graph: rn.server(
                "~/get_transition_graph",
                &msg::service_type("GetAvailableTransitions"),
            )?,
        };
        let events =
            rn.publisher::<msg::TransitionEvent>("~/transition_event", qos::reliable(10))?;
        let machine = Lifecycle::new();
        let shared = Arc::new(AtomicU8::new(machine.state().id()));
        let (tx, incoming) = mpsc::channel(QUEUE);
        let task = tokio::spawn(serve(
            queries,
            Arc::clone(&change_state),
            Arc::clone(&clear_fault),
            Arc::clone(&shared),
            tx,
            rn.logger.clone(),
        ));
        Ok(Self {
            machine,
            shared,
            incoming,
            change_state,
            clear_fault,
            events,
            logger: rn.logger.clone(),
            task,
        })
    }

    /// The current state (a transition state while a change is pending).
    pub fn state(&self) -> State {
        self.machine.state()
    }

    /// Whether the node is active (the only state in which it may act).
    pub fn is_active(&self) -> bool {
        self.machine.is_active()
    }

    /// The state machine.
    pub fn machine(&self) -> &Lifecycle {
        &self.machine
    }

    /// The next request only the node can answer. Cancel-safe: it awaits only a channel
    /// receive and does the rest without yielding, so a `select!` may drop it at any time
    /// without losing a request. A change_state naming a transition the current state does
    /// not offer (or arriving while another is pending) is refused here (success false)
    /// and never returned.
    pub async fn next(&mut self) -> LifecycleRequest {
        loop {
            let Some(incoming) = self.incoming.recv().await else {
                // The query task is gone (it only ends if the runtime shuts down).
                return std::future::pending().await;
            };
            match incoming {
                Incoming::ClearFault(id) => return LifecycleRequest::ClearFault(ClearFault { id }),
                Incoming::ChangeState(id, req) => {
                    let t = &req.transition;
                    match self
                        .machine
                        .begin(TransitionRequest::from_msg(t.id, &t.label))
                    {
                        Ok(pending) => {
                            self.started(&pending);
                            return LifecycleRequest::ChangeState(PendingChange { id, pending });
                        }
                        Err(e) => {
                            self.logger.warn(&format!("change_state refused: {e}"));
                            self.reply_change(id, false);
                        }
                    }
                }
            }
        }
    }

    /// Finishes a client's transition: runs the node's `callback` for it (in the transition
    /// state), publishes the events, then answers the client (success only for
    /// [`CallbackResult::Success`], as rclcpp). The callback's message, if any, goes into the
    /// log line. Returns the state the node is now in.
    pub fn complete<O: Into<Outcome>>(
        &mut self,
        change: PendingChange,
        callback: impl FnOnce(Transition) -> O,
    ) -> PrimaryState {
        let PendingChange { id, pending } = change;
        let outcome = callback(pending.transition()).into();
        let done = self.finish(pending, outcome);
        self.reply_change(id, done.success);
        done.state
    }

    /// A transition the node starts itself (e.g. configure and activate at start-up):
    /// begins it, runs `callback` in the transition state, finishes it with the result, and
    /// reports it as a client's transition is reported.
    pub fn local_transition<O: Into<Outcome>>(
        &mut self,
        transition: Transition,
        callback: impl FnOnce(Transition) -> O,
    ) -> Result<PrimaryState, LifecycleError> {
        let pending = self.machine.begin(transition.into())?;
        self.started(&pending);
        let outcome = callback(transition).into();
        Ok(self.finish(pending, outcome).state)
    }

    /// The node drops out of active on a latched fault: active -> deactivating -> inactive,
    /// both steps published and logged with `reason`. False (and nothing done) unless the
    /// node is active.
    pub fn fail_from_active(&mut self, reason: &str) -> bool {
        match self.machine.fail_from_active() {
            Err(_) => false,
            Ok(done) => {
                self.shared
                    .store(self.machine.state().id(), Ordering::Release);
                for step in done.steps.iter() {
                    self.publish_transition(step);
                }
                self.logger.warn(&format!(
                    "deactivated: {reason} (active -> deactivating -> inactive)"
                ));
                true
            }
        }
    }

    /// Answers a `~/clear_fault` call: `Ok(message)` is success, `Err(why)` a refusal.
    pub fn answer_clear_fault(&self, call: ClearFault, result: Result<String, String>) {
        let reply = match result {
            Ok(message) => TriggerResponse {
                success: true,
                message,
            },
            Err(message) => TriggerResponse {
                success: false,
                message,
            },
        };
        if let Err(e) = self.clear_fault.send_response(call.id, reply) {
            self.logger
                .warn(&format!("could not answer clear_fault: {e:?}"));
        }
    }

    /// Publishes one step on `~/transition_event`. A full queue drops the event rather than
    /// stall the node's loop.
    pub fn publish_transition(&self, step: &TransitionDescription) {
        let timestamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let event = msg::TransitionEvent {
            timestamp,
            transition: transition_msg(step.transition),
            start_state: state_msg(step.start),
            goal_state: state_msg(step.goal),
        };
        if let Err(e) = self.events.publish(event) {
            self.logger
                .debug(&format!("transition event not published: {e:?}"));
        }
    }

    fn started(&self, pending: &Pending) {
        self.shared
            .store(self.machine.state().id(), Ordering::Release);
        self.publish_transition(pending.step());
    }

    fn finish(&mut self, pending: Pending, outcome: Outcome) -> Finished {
        let (t, start, mid) = (
            pending.transition(),
            pending.start(),
            pending.intermediate(),
        );
        let done = self.machine.finish(pending, outcome.result);
        self.shared
            .store(self.machine.state().id(), Ordering::Release);
        for step in done.steps.iter() {
            self.publish_transition(step);
        }
        let mut path = format!("{start} -> {mid}");
        for step in done.steps.iter() {
            path.push_str(" -> ");
            path.push_str(step.goal.label());
        }
        if !outcome.message.is_empty() {
            path.push_str(": ");
            path.push_str(&outcome.message);
        }
        match outcome.result {
            CallbackResult::Success => self.logger.info(&format!("transition {t}: {path}")),
            CallbackResult::Failure => self.logger.warn(&format!("transition {t} failed: {path}")),
            CallbackResult::Error => self
                .logger
                .error(&format!("transition {t} raised an error: {path}")),
        }
        done
    }

    fn reply_change(&self, id: RmwRequestId, success: bool) {
        if let Err(e) = self
            .change_state
            .send_response(id, msg::ChangeStateResponse { success })
        {
            self.logger
                .warn(&format!("could not answer change_state: {e:?}"));
        }
    }
}

/// `lifecycle_msgs/msg/State` of a state.
pub fn state_msg(s: State) -> msg::State {
    msg::State {
        id: s.id(),
        label: s.label().to_string(),
    }
}

/// `lifecycle_msgs/msg/Transition` of a transition.
pub fn transition_msg(t: Transition) -> msg::Transition {
    msg::Transition {
        id: t.id(),
        label: t.label().to_string(),
    }
}

/// `lifecycle_msgs/msg/TransitionDescription` of a transition.
pub fn description_msg(d: &TransitionDescription) -> msg::TransitionDescription {
    msg::TransitionDescription {
        transition: transition_msg(d.transition),
        start_state: state_msg(d.start),
        goal_state: state_msg(d.goal),
    }
}

/// The services answered from the state alone.
struct Queries {
    get_state: Server<msg::GetStateRequest, msg::GetStateResponse>,
    get_available_states: Server<msg::GetAvailableStatesRequest, msg::GetAvailableStatesResponse>,
    get_available_transitions:
        Server<msg::GetAvailableTransitionsRequest, msg::GetAvailableTransitionsResponse>,
    get_transition_graph:
        Server<msg::GetAvailableTransitionsRequest, msg::GetAvailableTransitionsResponse>,
}

async fn reply<Q, A>(server: &Server<Q, A>, id: RmwRequestId, answer: A, what: &str, log: &Logger)
where
    Q: Message + 'static,
    A: Message + 'static,
{
    if let Err(e) = server.async_send_response(id, answer).await {
        log.warn(&format!("could not answer {what}: {e:?}"));
    }
}

/// The query task: answers the four queries from `shared` and passes change_state and
/// clear_fault calls on to the node.
async fn serve(
    q: Queries,
    change_state: Arc<ChangeStateServer>,
    clear_fault: Arc<TriggerServer>,
    shared: Arc<AtomicU8>,
    tx: mpsc::Sender<Incoming>,
    log: Logger,
) {
    use futures::StreamExt;
    let current = || State::from_id(shared.load(Ordering::Acquire)).unwrap_or(State::Unknown);
    let mut get_state = q.get_state.receive_request_stream();
    let mut get_states = q.get_available_states.receive_request_stream();
    let mut get_transitions = q.get_available_transitions.receive_request_stream();
    let mut get_graph = q.get_transition_graph.receive_request_stream();
    let mut changes = change_state.receive_request_stream();
    let mut clears = clear_fault.receive_request_stream();
    let bad = |what: &str, e: &dyn std::fmt::Debug| log.warn(&format!("bad {what} request: {e:?}"));
    loop {
        tokio::select! {
            Some(r) = get_state.next() => match r {
                Ok((id, _)) => {
                    let answer = msg::GetStateResponse { current_state: state_msg(current()) };
                    reply(&q.get_state, id, answer, "get_state", &log).await;
                }
                Err(e) => bad("get_state", &e),
            },
            Some(r) = get_states.next() => match r {
                Ok((id, _)) => {
                    let answer = msg::GetAvailableStatesResponse {
                        available_states: State::ALL.into_iter().map(state_msg).collect(),
                    };
                    reply(&q.get_available_states, id, answer, "get_available_states", &log).await;
                }
                Err(e) => bad("get_available_states", &e),
            },
            Some(r) = get_transitions.next() => match r {
                Ok((id, _)) => {
                    let answer = msg::GetAvailableTransitionsResponse {
                        available_transitions: current()
                            .available_transitions()
                            .iter()
                            .map(description_msg)
                            .collect(),
                    };
                    reply(&q.get_available_transitions, id, answer, "get_available_transitions", &log).await;
                }
                Err(e) => bad("get_available_transitions", &e),
            },
            Some(r) = get_graph.next() => match r {
                Ok((id, _)) => {
                    let answer = msg::GetAvailableTransitionsResponse {
                        available_transitions: GRAPH.iter().map(description_msg).collect(),
                    };
                    reply(&q.get_transition_graph, id, answer, "get_transition_graph", &log).await;
                }
                Err(e) => bad("get_transition_graph", &e),
            },
            Some(r) = changes.next() => match r {
                Ok((id, req)) => {
                    if tx.try_send(Incoming::ChangeState(id, req)).is_err() {
                        log.warn("change_state refused: the node is not taking requests");
                        let answer = msg::ChangeStateResponse { success: false };
                        reply(&*change_state, id, answer, "change_state", &log).await;
                    }
                }
                Err(e) => bad("change_state", &e),
            },
            Some(r) = clears.next() => match r {
                Ok((id, _)) => {
                    if tx.try_send(Incoming::ClearFault(id)).is_err() {
                        let answer = TriggerResponse {
                            success: false,
                            message: "the node is not taking requests".into(),
                        };
                        reply(&*clear_fault, id, answer, "clear_fault", &log).await;
                    }
                }
                Err(e) => bad("clear_fault", &e),
            },
        }
    }
}
