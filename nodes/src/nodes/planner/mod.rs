//! The planner node: serves `~/plan` (pe_hybrid_msgs/srv/PlanTrajectory), solves with the
//! core's iLQG from the arm's measured state, publishes the result on `~/trajectory`
//! (reliable, transient local; and as `trajectory_msgs/JointTrajectory` on
//! `~/joint_trajectory`) before replying, and with `execute: true` stamps it to start
//! `execute_lead` seconds after the latest joint state, on the plant's clock. It also serves
//! the `~/execute_task` action (plan, execute, feedback, cancel, result) and `~/stop`
//! ([`serve`]).

mod mpc_loop;
mod serve;
pub use serve::run;

use crate::convert::{excite_msg, trajectory_msg};
use crate::ros::params::NodeParams;
use pe_hybrid::admission::Envelope;
use pe_hybrid::identify::excite::{Excitation, ExciteSettings};
use pe_hybrid::identify::excite_plan::excite_plan;
use pe_hybrid::model::ModelParams;
use pe_hybrid::mpc::MpcSettings;
use pe_hybrid::phases::PhaseSettings;
use pe_hybrid::plan::plan;
use pe_hybrid::preset::{Overrides, Preset, TaskType};
use pe_hybrid::State;
use pe_hybrid_msgs::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What the planner does with a goal that comes while another executes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BusyGoal {
    /// Refuse it.
    Reject,
    /// End the running one as "preempted"; the new plan takes over from where the arm will
    /// be.
    Preempt,
}

/// The planner's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerParams {
    /// Preset for `task: swing` when the request names none.
    pub swing_preset: String,
    /// Preset for `task: swing_up` when the request names none.
    pub swing_up_preset: String,
    /// Longest duration a request may ask for [s].
    pub max_duration: f64,
    /// Execution starts this long after the latest joint state [s].
    pub execute_lead: f64,
    /// A joint state older than this (wall time) is not the arm's current state [s].
    pub state_timeout: f64,
    /// An executed swing's lead-in and controlled end, and the gentle motor limit of both
    /// (also the excite task's lead-in and end) (docs/model.md §12).
    pub phases: PhaseSettings,
    /// A goal that comes while another executes: `reject` it, or `preempt` the running one
    /// (which ends as "preempted", the new plan taking over from where the arm will be).
    pub busy_goal: BusyGoal,
    /// Feedback of `~/execute_task` this often [Hz].
    pub feedback_rate: f64,
    /// The joint planned for, as the joint states name it (the plant bridge's `joint_name`).
    pub joint_name: String,
    /// An execution by receding horizon (a request's `mpc`): the horizon and the iLQG
    /// iterations per cycle (docs/model.md §15).
    pub mpc: MpcSettings,
    pub model: ModelParams,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            swing_preset: "paper-deg".into(),
            swing_up_preset: "paper-swing-up".into(),
            max_duration: 30.0,
            execute_lead: 0.2,
            state_timeout: 1.0,
            phases: PhaseSettings::default(),
            busy_goal: BusyGoal::Reject,
            feedback_rate: 10.0,
            joint_name: crate::topics::JOINT.into(),
            mpc: MpcSettings::default(),
            model: ModelParams::default(),
        }
    }
}

impl NodeParams for PlannerParams {
    fn runtime_keys() -> &'static [&'static str] {
        &["busy_goal"]
    }

    fn validate(&self) -> Result<(), String> {
        for (key, name, task) in [
            ("swing_preset", &self.swing_preset, TaskType::Swing),
            ("swing_up_preset", &self.swing_up_preset, TaskType::SwingUp),
        ] {
            let p = Preset::builtin(name).map_err(|e| format!("parameter `{key}`: {e}"))?;
            if p.task != task {
                return Err(format!(
                    "parameter `{key}` = {name} is a {} preset",
                    p.task.name()
                ));
            }
        }
        let range = |key: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!(
                    "parameter `{key}` = {v} is out of range: must be in [{lo}, {hi}]"
                ))
            }
        };
        range(
            "max_duration",
            self.max_duration,
            0.004,
            pe_hybrid::preset::MAX_DURATION,
        )?;
        range("execute_lead", self.execute_lead, 0.0, 10.0)?;
        range("state_timeout", self.state_timeout, 0.0, 60.0)?;
        range("feedback_rate", self.feedback_rate, 0.1, 250.0)?;
        crate::nodes::control_loop::validate_joint_name(&self.joint_name)?;
        self.mpc
            .validate(self.model.dt)
            .map_err(|e| format!("parameter {e}"))?;
        self.phases
            .validate()
            .map_err(|e| format!("parameter {}", e.replacen('`', "`phases.", 1)))?;
        self.model.validate().map_err(|e| format!("model.{e}"))
    }
}

/// The latest arm state the planner has seen.
#[derive(Debug, Clone, Copy)]
pub(super) struct ArmState {
    pub stamp: f64,
    pub theta: f64,
    pub theta_dot: f64,
    /// The PAM torque the bridge measured last (`PamState.torque`) [N m].
    pub pam_torque: f64,
    /// The PAM pressure with it (`PamState.pressure`) [MPa]; NaN when none was seen.
    pub pam_pressure: f64,
    pub received: Instant,
}

impl ArmState {
    /// The state a plan starts from ([`pe_hybrid::model::measured_state`]).
    pub fn state(&self, model: &ModelParams) -> State {
        pe_hybrid::model::measured_state(
            model,
            self.theta,
            self.theta_dot,
            self.pam_torque,
            self.pam_pressure,
        )
    }

    /// Where the arm, moving with no plan in force, will be at `t`, and `t`
    /// ([`pe_hybrid::stopping::free_state_at`]).
    pub fn free_at(&self, model: &ModelParams, t: f64) -> (State, f64) {
        let m = (
            self.theta,
            self.theta_dot,
            self.pam_torque,
            self.pam_pressure,
        );
        let t = t.max(self.stamp);
        (
            pe_hybrid::stopping::free_state_at(model, m, self.stamp, t),
            t,
        )
    }
}

fn finite_non_negative(field: &str, v: f64) -> Result<Option<f64>, String> {
    if !v.is_finite() || v < 0.0 {
        Err(format!(
            "`{field}` = {v} must be a finite number >= 0 (0 = preset default)"
        ))
    } else if v == 0.0 {
        Ok(None)
    } else {
        Ok(Some(v))
    }
}

/// What a request asks for, checked.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// An iLQG plan of a preset, with overrides.
    Plan(Box<(Preset, Overrides)>),
    /// The identification experiment (docs/model.md §10).
    Excite(ExciteSettings),
}

/// The longest excitation a request may ask for [s]. It is the excite task's own limit:
/// `max_duration` bounds what the optimizer is asked to solve, and the experiment is not
/// solved.
pub const MAX_EXCITE_DURATION: f64 = 120.0;

/// The excitation a request asks for: `duration` (default 40 s), `offset` = the set
/// point's centre, `amplitude` = its half range, `frequency` = the chirp's last frequency
/// (0 = the defaults).
fn interpret_excite(
    req: &PlanTrajectoryRequest,
    model: &ModelParams,
) -> Result<ExciteSettings, String> {
    if !req.preset.is_empty() {
        return Err(format!(
            "`preset` = {:?}: the excite task takes no preset",
            req.preset
        ));
    }
    if !req.offset.is_finite() {
        return Err(format!("`offset` = {} must be finite", req.offset));
    }
    if req.target_angle != 0.0 {
        return Err(format!(
            "`target_angle` = {}: the excite task has no target (use `offset` for its centre)",
            req.target_angle
        ));
    }
    let mut s = ExciteSettings {
        duration: 40.0,
        ..Default::default()
    };
    if let Some(d) = finite_non_negative("duration", req.duration)? {
        if d > MAX_EXCITE_DURATION {
            return Err(format!(
                "`duration` = {d} s is over the excite task's maximum of {MAX_EXCITE_DURATION} s"
            ));
        }
        s.duration = d;
    }
    if req.offset != 0.0 {
        s.center = req.offset;
    }
    if let Some(a) = finite_non_negative("amplitude", req.amplitude)? {
        s.sweep = a;
    }
    if let Some(f) = finite_non_negative("frequency", req.frequency)? {
        s.chirp_end_hz = f;
    }
    s.validate(model).map_err(|e| {
        e.to_string()
            .replace("`excite.duration`", "`duration`")
            .replace("`excite.center`", "`offset`")
            .replace("`excite.sweep`", "`amplitude`")
            .replace("`excite.chirp_end_hz`", "`frequency`")
    })?;
    Ok(s)
}

/// Every numeric field of a request, used by its task or not: finite and inside the range
/// it has where a task uses it, so that an absurd value is refused by name wherever it is.
fn check_fields(req: &PlanTrajectoryRequest, params: &PlannerParams) -> Result<(), String> {
    let longest = params.max_duration.max(MAX_EXCITE_DURATION);
    for (field, value, lo, hi, unit) in [
        ("frequency", req.frequency, 0.0, 50.0, "Hz"),
        ("amplitude", req.amplitude, 0.0, 3.2, "rad"),
        ("offset", req.offset, -3.2, 3.2, "rad"),
        ("target_angle", req.target_angle, -10.0, 10.0, "rad"),
        ("duration", req.duration, 0.0, longest, "s"),
    ] {
        if !(value.is_finite() && (lo..=hi).contains(&value)) {
            return Err(format!(
                "`{field}` = {value} must be a finite number in [{lo}, {hi}] {unit} (0 = the default)"
            ));
        }
    }
    Ok(())
}

/// The fields a task does not use that were set anyway: they are ignored, and the reply
/// says so.
pub fn ignored_fields(req: &PlanTrajectoryRequest) -> Vec<String> {
    let unused: &[(&str, f64)] = match req.task.as_str() {
        "swing" => &[("target_angle", req.target_angle)],
        "swing_up" => &[
            ("frequency", req.frequency),
            ("amplitude", req.amplitude),
            ("offset", req.offset),
        ],
        _ => &[],
    };
    unused
        .iter()
        .filter(|(_, v)| *v != 0.0)
        .map(|(k, v)| format!("`{k}` = {v} (the {} task does not use it)", req.task))
        .collect()
}

/// Checks a request and turns it into what to plan: its fields, then what it asks of the
/// arm (`envelope`: the joint's range and what holds it, docs/model.md §12).
pub fn interpret(
    req: &PlanTrajectoryRequest,
    params: &PlannerParams,
    envelope: &Envelope,
) -> Result<Request, String> {
    check_fields(req, params)?;
    let request = interpret_fields(req, params)?;
    match &request {
        Request::Plan(p) => {
            let (preset, overrides) = &**p;
            let spec = preset
                .to_spec(overrides)
                .map_err(|e| format!("{e}"))?
                .executed_from(State::zeros(), params.phases);
            envelope.check(&spec, &params.model)?;
        }
        Request::Excite(s) => envelope.check_excite(s)?,
    }
    Ok(request)
}

fn interpret_fields(
    req: &PlanTrajectoryRequest,
    params: &PlannerParams,
) -> Result<Request, String> {
    if req.mpc && !req.execute {
        return Err(
            "`mpc` = true needs `execute` = true: a receding horizon re-plans from the arm's state while it runs"
                .into(),
        );
    }
    let task = match req.task.as_str() {
        "swing" => TaskType::Swing,
        "swing_up" => TaskType::SwingUp,
        "excite" if req.mpc => {
            return Err(
                "`mpc` = true with `task` = \"excite\": the excitation is a fixed experiment; MPC runs \"swing\" and \"swing_up\""
                    .into(),
            )
        }
        "excite" => return interpret_excite(req, &params.model).map(Request::Excite),
        other => {
            return Err(format!(
                "`task` = \"{other}\" is unknown: use \"swing\", \"swing_up\" or \"excite\""
            ))
        }
    };
    let name = if req.preset.is_empty() {
        match task {
            TaskType::Swing => params.swing_preset.clone(),
            TaskType::SwingUp => params.swing_up_preset.clone(),
        }
    } else {
        req.preset.clone()
    };
    let preset = Preset::builtin(&name).map_err(|e| format!("`preset`: {e}"))?;
    if preset.task != task {
        return Err(format!(
            "`preset` = {name} is a {} preset, not a {} one",
            preset.task.name(),
            task.name()
        ));
    }
    if !req.offset.is_finite() {
        return Err(format!("`offset` = {} must be finite", req.offset));
    }
    if !req.target_angle.is_finite() {
        return Err(format!(
            "`target_angle` = {} must be finite",
            req.target_angle
        ));
    }
    let duration = finite_non_negative("duration", req.duration)?;
    if let Some(d) = duration {
        if d > params.max_duration {
            return Err(format!(
                "`duration` = {d} s is over the maximum of {} s (parameter max_duration)",
                params.max_duration
            ));
        }
    }
    if duration.is_none() && preset.duration > params.max_duration {
        return Err(format!(
            "the preset's duration {} s is over max_duration {} s",
            preset.duration, params.max_duration
        ));
    }
    let overrides = Overrides {
        frequency: finite_non_negative("frequency", req.frequency)?,
        amplitude: finite_non_negative("amplitude", req.amplitude)?,
        offset: (req.offset != 0.0).then_some(req.offset),
        duration,
        target_angle: (req.target_angle != 0.0).then_some(req.target_angle),
    };
    // The preset's own range checks, naming the field.
    preset.to_spec(&overrides).map_err(|e| format!("{e}"))?;
    Ok(Request::Plan(Box::new((preset, overrides))))
}

/// A solved request: the trajectory to publish and what the reply and the log say of it.
pub(super) struct Solved {
    pub msg: HybridTrajectory,
    pub what: String,
    pub n_steps: usize,
    pub cost: f64,
    pub iterations: usize,
    pub solve_ms: f64,
    pub converged: bool,
    pub stop: String,
    /// The plan itself (a swing or swing-up: what an MPC starts from).
    pub plan: Option<Box<pe_hybrid::plan::Plan>>,
}

/// Solves `request` from `x0` (the arm's state when it is to be executed) on `model`
/// (blocking: run it off the executor). An executed swing gets the lead-in and end of
/// `phases`. The message is stamped by the caller.
pub(super) fn solve(
    request: &Request,
    x0: Option<State>,
    model: &ModelParams,
    phases: &PhaseSettings,
) -> Result<Solved, String> {
    match request {
        Request::Plan(p) => {
            let (preset, overrides) = &**p;
            let mut spec = preset.to_spec(overrides).expect("checked by interpret");
            if let Some(x) = x0 {
                spec = spec.executed_from(x, *phases);
            }
            let p =
                plan(model, &spec, &preset.solver, |_| {}).map_err(|e| format!("solver: {e}"))?;
            let m = p.metrics;
            let phased =
                p.span.tracking_start > 0 || p.span.tracking_end < p.solution.controls.len();
            let what = if phased {
                format!(
                    "{} with preset {} ({:.1} s lead-in, {:.1} s end: {}; motor peak {:.1} N m outside the task)",
                    preset.task.name(),
                    preset.name,
                    p.span.tracking_start as f64 * p.dt,
                    (p.solution.controls.len() - p.span.tracking_end) as f64 * p.dt,
                    if p.span.hold_at_end { "hold" } else { "rest" },
                    m.peak_gentle_motor_torque
                )
            } else {
                format!("{} with preset {}", preset.task.name(), preset.name)
            };
            Ok(Solved {
                msg: trajectory_msg(&p, 0, None),
                what,
                n_steps: p.solution.controls.len(),
                cost: m.cost,
                iterations: m.iterations,
                solve_ms: m.solve_ms,
                converged: m.stop.converged(),
                stop: format!("{:?}", m.stop),
                plan: Some(Box::new(p)),
            })
        }
        Request::Excite(settings) => {
            let t = Instant::now();
            let e = Excitation::new(settings, model).map_err(|e| e.to_string())?;
            let x = x0.unwrap_or(State::new(settings.center, 0.0, 0.0));
            let p = excite_plan(&e, model, &x, phases.lead_in_motor_limit);
            Ok(Solved {
                msg: excite_msg(&p, 0, None),
                what: format!(
                    "excite for {} s after a {:.1} s lead-in (centre {} rad, sweep {} rad, chirp to {} Hz)",
                    settings.duration, p.lead_in, settings.center, settings.sweep, settings.chirp_end_hz
                ),
                n_steps: p.states.len(),
                cost: 0.0,
                iterations: 0,
                solve_ms: t.elapsed().as_secs_f64() * 1e3,
                converged: true,
                stop: "Excitation".into(),
                plan: None,
            })
        }
    }
}

pub(super) fn failure(message: String) -> PlanTrajectoryResponse {
    PlanTrajectoryResponse {
        success: false,
        message,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(task: &str) -> PlanTrajectoryRequest {
        PlanTrajectoryRequest {
            task: task.into(),
            frequency: 2.0,
            ..Default::default()
        }
    }

    fn envelope() -> Envelope {
        Envelope::new(&pe_hybrid::safety::SafetyConfig::default(), 30.0)
    }

    fn interpret(r: &PlanTrajectoryRequest, p: &PlannerParams) -> Result<Request, String> {
        super::interpret(r, p, &envelope())
    }

    #[test]
    fn requests_are_checked_field_by_field() {
        let p = PlannerParams::default();
        assert!(interpret(&req("swing"), &p).is_ok());
        assert!(interpret(&req("swing_up"), &p).is_ok());
        assert!(matches!(
            interpret(&req("excite"), &p),
            Ok(Request::Excite(ExciteSettings { duration: 40.0, .. }))
        ));
        let cases = [
            (req("jump"), "`task`"),
            (
                PlanTrajectoryRequest {
                    frequency: -1.0,
                    ..req("swing")
                },
                "`frequency`",
            ),
            (
                PlanTrajectoryRequest {
                    frequency: f64::NAN,
                    ..req("swing")
                },
                "`frequency`",
            ),
            (
                PlanTrajectoryRequest {
                    frequency: 99.0,
                    ..req("swing")
                },
                "frequency",
            ),
            (
                PlanTrajectoryRequest {
                    duration: 31.0,
                    ..req("swing")
                },
                "max_duration",
            ),
            (
                PlanTrajectoryRequest {
                    amplitude: f64::INFINITY,
                    ..req("swing")
                },
                "`amplitude`",
            ),
            (
                PlanTrajectoryRequest {
                    preset: "paper-deg".into(),
                    ..req("swing_up")
                },
                "`preset`",
            ),
            (
                PlanTrajectoryRequest {
                    target_angle: f64::NAN,
                    ..req("swing_up")
                },
                "`target_angle`",
            ),
            (
                PlanTrajectoryRequest {
                    preset: "paper-deg".into(),
                    ..req("excite")
                },
                "`preset`",
            ),
            (
                PlanTrajectoryRequest {
                    duration: 500.0,
                    ..req("excite")
                },
                "`duration`",
            ),
            (
                PlanTrajectoryRequest {
                    amplitude: f64::NAN,
                    ..req("excite")
                },
                "`amplitude`",
            ),
            (
                PlanTrajectoryRequest {
                    frequency: 9.0,
                    ..req("excite")
                },
                "`frequency`",
            ),
            (
                PlanTrajectoryRequest {
                    target_angle: 1.0,
                    ..req("excite")
                },
                "`target_angle`",
            ),
        ];
        for (r, field) in cases {
            let e = interpret(&r, &p).unwrap_err();
            assert!(e.contains(field), "{r:?}: {e}");
        }
    }
}
