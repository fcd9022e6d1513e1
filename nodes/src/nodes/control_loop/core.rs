//! The controller loop's logic with no I/O: the messages a controller node receives and the
//! watchdog's ticks in, the command, `~/controller_state`, log lines and diagnostics out.
//! [`super::run`] wires it to DDS; tests drive it directly.

use super::{ControlLaw, ControllerParams};
use crate::convert::planned_trajectory;
use crate::nodes::bridge_status::BridgeStatus;
use crate::ros::time::to_seconds;
use pe_hybrid::control::{Arrival, ControllerStep, Sample, Switch};
use pe_hybrid_msgs::*;
use std::time::{Duration, Instant};

/// Something the loop has to say: a log line or a diagnostic report.
#[derive(Debug, Clone, PartialEq)]
pub enum Note {
    Debug(String),
    Info(String),
    Warn(String),
    Error(String),
    /// A `/diagnostics` report (level, message, values, plant time).
    Diag(u8, String, Vec<(&'static str, String)>, f64),
}

/// What one event asks the node to do. Cleared by [`LoopCore::take`]; its buffers keep their
/// capacity, so a step that says nothing allocates nothing here.
#[derive(Debug)]
pub struct Outbox<M> {
    /// The command to publish.
    pub command: Option<M>,
    /// The `~/controller_state` to publish.
    pub controller_state: Option<JointTrajectoryControllerState>,
    pub notes: Vec<Note>,
}

impl<M> Default for Outbox<M> {
    fn default() -> Self {
        Self {
            command: None,
            controller_state: None,
            notes: Vec::with_capacity(8),
        }
    }
}

/// One controller node's loop.
pub struct LoopCore<L: ControlLaw> {
    step: ControllerStep<L::Core>,
    params: L::Params,
    out: Outbox<L::Msg>,
    /// The load cell's last reading (stamp [ns], torque).
    last_pam: Option<(i64, f64)>,
    /// The last joint state taken: when, its header, its plant time.
    last_state: Option<(Instant, Header, f64)>,
    /// The sample of the last joint state taken.
    last_sample: Option<Sample>,
    stale: bool,
    /// While the suite block differs from the plant bridge's: its diagnostic (and only safe
    /// commands are sent).
    mismatch: Option<String>,
    /// Whether the plant bridge applies commands, as far as its diagnostics tell.
    bridge_applies: bool,
    steps: u64,
    last_status: Option<(L::Status, Instant)>,
}

impl<L: ControlLaw> LoopCore<L> {
    pub fn new(params: L::Params) -> Result<Self, String> {
        Ok(Self {
            step: ControllerStep::new(L::core(&params)?),
            params,
            out: Outbox::default(),
            last_pam: None,
            last_state: None,
            last_sample: None,
            stale: false,
            mismatch: None,
            bridge_applies: true,
            steps: 0,
            last_status: None,
        })
    }

    /// What the last event asked for; the outbox is empty afterwards until the next one.
    pub fn outbox(&mut self) -> &mut Outbox<L::Msg> {
        &mut self.out
    }

    /// The parameters in force.
    pub fn params(&self) -> &L::Params {
        &self.params
    }

    /// The controller's step (its plans and law).
    pub fn step(&self) -> &ControllerStep<L::Core> {
        &self.step
    }

    /// The sample the last joint state taken gave the law.
    pub fn last_sample(&self) -> Option<Sample> {
        self.last_sample
    }

    fn plant_time(&self) -> f64 {
        self.last_state.as_ref().map_or(0.0, |s| s.2)
    }

    fn note(&mut self, n: Note) {
        self.out.notes.push(n);
    }

    fn diag(&mut self, level: u8, message: String, stamp: f64) {
        self.out
            .notes
            .push(Note::Diag(level, message, Vec::new(), stamp));
    }

    /// The load cell's reading (`pam/state`).
    pub fn on_pam_state(&mut self, m: &PamState) {
        if m.torque.is_finite() {
            self.last_pam = Some((m.header.stamp.to_nanos(), m.torque));
        }
    }

    /// The plant bridge's suite block (`suite`).
    pub fn on_suite(&mut self, text: &str) {
        match crate::convert::suite_mismatch(&self.params.suite(), text) {
            Ok(None) => {
                if self.mismatch.take().is_some() {
                    self.note(Note::Info(
                        "the suite block agrees with the plant bridge's again".into(),
                    ));
                }
            }
            Ok(Some(d)) => {
                let msg = mismatch_message(&d);
                self.note(Note::Error(msg.clone()));
                self.diag(DiagnosticStatus::ERROR, msg.clone(), self.plant_time());
                self.mismatch = Some(msg);
            }
            Err(e) => self.note(Note::Warn(format!(
                "unreadable suite block from the plant bridge: {e}"
            ))),
        }
    }

    /// The plant bridge's status (from `/diagnostics`).
    pub fn on_bridge_status(&mut self, b: &BridgeStatus) {
        let applies = b.applies_commands();
        if self.bridge_applies && !applies && self.step.current().is_some() {
            self.note(Note::Info(format!(
                "the plant bridge stopped applying commands ({}): the plans followed are dropped",
                b.mode
            )));
            let _ = self.step.clear();
        }
        self.bridge_applies = applies;
    }

    /// A trajectory from the planner.
    pub fn on_trajectory(&mut self, m: &HybridTrajectory) {
        let plan = match planned_trajectory(m) {
            Ok(Some(p)) => p,
            Ok(None) => {
                return self.note(Note::Debug(format!(
                    "plan {} is not to be executed",
                    m.plan_id
                )))
            }
            Err(e) => {
                let msg = format!("rejected trajectory {}: {e}", m.plan_id);
                self.note(Note::Warn(msg.clone()));
                return self.diag(DiagnosticStatus::WARN, msg, self.plant_time());
            }
        };
        let dt = plan.dt;
        match self.step.receive(plan) {
            Arrival::Policy | Arrival::Stale => {}
            Arrival::Ended { plan_id } => self.note(Note::Info(format!(
                "plan {plan_id} ended before it arrived: not followed"
            ))),
            Arrival::New {
                plan_id,
                steps,
                start,
                late_by,
                waits_for,
            } => {
                self.note(Note::Info(format!(
                    "plan {plan_id} ({steps} steps) starts at t = {start:.3} s"
                )));
                if let Some(late) = late_by {
                    let msg = format!(
                        "plan {plan_id} arrived {late:.3} s after its start: its first {} steps are skipped (raise the planner's execute_lead)",
                        (late / dt).ceil()
                    );
                    self.note(Note::Warn(msg.clone()));
                    self.diag(DiagnosticStatus::WARN, msg, self.plant_time());
                }
                if let Some(from) = waits_for {
                    self.note(Note::Info(format!(
                        "plan {plan_id} takes over from plan {from} at t = {start:.3} s"
                    )));
                }
            }
        }
    }

    /// A joint state at `now`: the command answering it (stamped like it).
    pub fn on_joint_state(&mut self, m: &JointState, now: Instant) {
        let t = to_seconds(&m.header.stamp);
        let Some(sample) = self.sample(m, t) else {
            return;
        };
        self.last_sample = Some(sample);
        if self.stale {
            self.note(Note::Info("joint states are back: resuming".into()));
            self.stale = false;
        }
        let advance = self.step.advance(&sample);
        self.note_advance(advance, t);
        if let Some(msg) = &self.mismatch {
            // Repeated (at most once a second, by `report`), so that a monitor that came
            // after the first report sees it too.
            let msg = msg.clone();
            self.diag(DiagnosticStatus::ERROR, msg, t);
            let safe = self.step.safe();
            self.out.command = Some(L::message(m.header.clone(), &safe));
            self.last_state = Some((now, m.header.clone(), t));
            return;
        }
        let out = self.step.command(&sample);
        let cmd = L::message(m.header.clone(), &out);
        let every = u64::from(self.params.controller_state_every());
        if L::CONTROLLER_STATE && every > 0 {
            if self.steps.is_multiple_of(every) {
                self.out.controller_state = L::controller_state(&sample, self.step.current(), &cmd);
            }
            self.steps += 1;
        }
        let status = L::status(&out);
        let report = self
            .last_status
            .is_none_or(|(s, at)| s != status || now.duration_since(at) >= Duration::from_secs(1));
        if report {
            let values = L::values(&cmd);
            self.out
                .notes
                .push(Note::Diag(L::level(&status), status.to_string(), values, t));
            self.last_status = Some((status, now));
        }
        self.out.command = Some(cmd);
        self.last_state = Some((now, m.header.clone(), t));
    }

    /// The sample of a joint state, or `None` (with a diagnostic) when it cannot be used.
    fn sample(&mut self, m: &JointState, t: f64) -> Option<Sample> {
        let joint = self.params.joint_name();
        let Some(i) = m.name.iter().position(|n| n == joint) else {
            let msg = format!(
                "rejected a joint state without joint `{joint}` (it names {:?})",
                m.name
            );
            self.diag(DiagnosticStatus::WARN, msg, t);
            return None;
        };
        let (Some(theta), Some(theta_dot)) =
            (m.position.get(i).copied(), m.velocity.get(i).copied())
        else {
            let msg = format!("rejected a joint state without position or velocity of `{joint}`");
            self.diag(DiagnosticStatus::WARN, msg, t);
            return None;
        };
        if !(theta.is_finite() && theta_dot.is_finite() && t.is_finite()) {
            let msg =
                format!("rejected a non-finite joint state (theta {theta}, theta_dot {theta_dot})");
            self.note(Note::Warn(msg.clone()));
            self.diag(DiagnosticStatus::WARN, msg, t);
            return None;
        }
        let stamp_ns = m.header.stamp.to_nanos();
        // The load cell's reading of this step, or of the one before if it is late.
        let window = (2.0 * self.params.period() * 1e9) as i64;
        let pam_torque = self
            .last_pam
            .filter(|(s, _)| *s <= stamp_ns && stamp_ns - *s <= window)
            .map(|(_, v)| v);
        Some(Sample {
            t,
            theta,
            theta_dot,
            pam_torque,
        })
    }

    fn note_advance(&mut self, a: pe_hybrid::control::step::Advance, t: f64) {
        if let Some(id) = a.dropped_unseen {
            self.note(Note::Info(format!(
                "plan {id} ended before this node saw the arm: not followed"
            )));
        }
        match a.switch {
            Switch::To(id) => self.note(Note::Info(format!("plan {id} took over at t = {t:.3} s"))),
            Switch::Finished(id) => self.note(Note::Info(format!("plan {id} finished"))),
            _ => {}
        }
    }

    /// New parameters (set at run time), from the next command on.
    pub fn on_params(&mut self, p: L::Params) {
        match L::reconfigure(self.step.law_mut(), &p) {
            Ok(()) => self.note(Note::Info(
                "parameters changed: applied from this step".into(),
            )),
            Err(e) => self.note(Note::Warn(format!(
                "parameters changed but not applied: {e}"
            ))),
        }
        self.params = p;
    }

    /// The watchdog's tick at `now`: a safe command once the joint states have stopped.
    pub fn on_tick(&mut self, now: Instant) {
        let p = &self.params;
        let limit = Duration::from_secs_f64(p.period() * p.stale_periods() as f64);
        let Some((at, header, t)) = &self.last_state else {
            return;
        };
        if now.duration_since(*at) <= limit {
            return;
        }
        let (header, t) = (header.clone(), *t);
        let msg = format!(
            "no joint state for {} periods: safe command",
            p.stale_periods()
        );
        if !self.stale {
            self.stale = true;
            self.note(Note::Warn(msg.clone()));
            let safe = self.step.safe();
            self.out.command = Some(L::message(header, &safe));
        }
        // Said again once a second while it lasts (a monitor that joins late, or a report
        // lost, still sees it).
        self.diag(DiagnosticStatus::WARN, msg, t);
    }
}

/// The diagnostic of a node whose suite block differs from the plant bridge's.
fn mismatch_message(difference: &str) -> String {
    format!(
        "this node's model or limits differ from the plant bridge's: {difference}; sending \
         only safe commands until they agree (restart it with the suite's parameters)"
    )
}
