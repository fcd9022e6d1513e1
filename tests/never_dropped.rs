//! Never a dropped arm: random goals, as a careless client or a bad script sends them, run
//! through the planner's own steps (the admission of what the arm allows, a plan from the
//! state the arm will be in, a controlled end when a goal is cut short, the next goal
//! spliced in) by the PAM converter and the motor stabilizer, with the plant bridge's safety
//! layer between them and the simulated arm, step for step at 250 Hz.
//!
//! For every sequence: the arm never leaves its range (no range fault latches, the true
//! angle stays inside the range and its fault margin); every goal that was admitted ends
//! held or at rest within [`SETTLE_TIMEOUT`] of its last plan; and after a goal's end the
//! arm does not move faster than [`SPEED_AFTER`].

use pe_hybrid::admission::Envelope;
use pe_hybrid::control::closed_loop::Controllers;
use pe_hybrid::control::{MotorSettings, PamPiGains, PlannedTrajectory};
use pe_hybrid::model::{HybridDynamics, ModelParams};
use pe_hybrid::phases::PhaseSettings;
use pe_hybrid::plan::plan;
use pe_hybrid::plant::{Command, Plant, SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::rest::RestDetector;
use pe_hybrid::safety::guard::Arbitration;
use pe_hybrid::safety::{Guard, SafetyConfig, SensorSnapshot};
use pe_hybrid::stopping::{predicted_state, stop_task, SwingParams};
use pe_hybrid::State;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// A goal is complete within this of its last plan's end, held or at rest [s] (the
/// planner's `SETTLE_TIMEOUT`).
const SETTLE_TIMEOUT: f64 = 5.0;
/// After a goal's end the arm moves no faster than this [rad/s].
const SPEED_AFTER: f64 = 1.0;
/// A new plan takes over this long after the latest joint state (the planner's
/// `execute_lead`).
const LEAD: f64 = 0.2;

#[derive(Debug, Clone, Copy)]
enum Task {
    Swing {
        frequency: f64,
        amplitude: f64,
        offset: f64,
        duration: f64,
    },
    SwingUp {
        target: f64,
        duration: f64,
    },
}

/// How a goal ends: run to its end, canceled after some seconds (a controlled end), or
/// preempted then by the next goal.
#[derive(Debug, Clone, Copy)]
enum Ending {
    ToTheEnd,
    CanceledAfter(f64),
    PreemptedAfter(f64),
}

fn task() -> impl Strategy<Value = Task> {
    prop_oneof![
        (0.1f64..6.0, 0.0f64..1.5, -1.2f64..3.5, 1.0f64..4.0).prop_map(
            |(frequency, amplitude, offset, duration)| Task::Swing {
                frequency,
                amplitude,
                offset,
                duration
            }
        ),
        (-1.2f64..3.8, 1.0f64..20.0)
            .prop_map(|(target, duration)| Task::SwingUp { target, duration }),
        // The swing-up the paper plans, and targets near the upright.
        (2.6f64..3.4).prop_map(|target| Task::SwingUp {
            target,
            duration: 5.0
        }),
    ]
}

fn ending() -> impl Strategy<Value = Ending> {
    prop_oneof![
        Just(Ending::ToTheEnd),
        (0.0f64..8.0).prop_map(Ending::CanceledAfter),
        (0.0f64..8.0).prop_map(Ending::PreemptedAfter),
    ]
}

/// The planner, the controllers, the safety layer and the arm.
struct Rig {
    model: ModelParams,
    safety: SafetyConfig,
    phases: PhaseSettings,
    envelope: Envelope,
    plant: SimPlant,
    guard: Guard,
    ctl: Controllers,
    /// Plans sent, newest last, with a swing's parameters.
    sent: Vec<(PlannedTrajectory, Option<SwingParams>)>,
    rest: RestDetector,
    next_id: u64,
    t: f64,
    /// Why the run broke an invariant, if it did.
    broken: Option<String>,
    /// The speed bound applies (after a goal's end, until the next one).
    quiet: bool,
}

impl Rig {
    fn new() -> Self {
        let model = ModelParams::default();
        let safety = SafetyConfig::default();
        let phases = PhaseSettings::default();
        let arb = Arbitration {
            period: model.dt,
            command_timeout_periods: 3,
            safe_together: true,
            pressure_range: (model.pam.regulator_min, model.pam.regulator_max),
            motor_range: 300.0,
            inertia: model.arm.inertia,
            mgl: model.mgl(),
        };
        let mut guard = Guard::new(safety, arb);
        let mut plant = SimPlant::new(&model, &SimConfig::default());
        let m = plant.read().unwrap();
        guard.sensor(0.0, &snapshot(&m));
        guard.activate(0.0).unwrap();
        Self {
            envelope: Envelope::new(&safety, phases.lead_in_motor_limit),
            ctl: Controllers::new(&model, PamPiGains::default(), MotorSettings::default()).unwrap(),
            model,
            safety,
            phases,
            plant,
            guard,
            sent: vec![],
            rest: RestDetector::default(),
            next_id: 0,
            t: 0.0,
            broken: None,
            quiet: false,
        }
    }

    fn break_with(&mut self, why: String) {
        self.broken.get_or_insert(why);
    }

    /// One period: the sensors, the controllers' commands through the safety layer, the arm.
    fn step(&mut self) {
        let m = self.plant.read().unwrap();
        self.t = m.time;
        self.rest.push(m.time, m.theta);
        self.guard.sensor(m.time, &snapshot(&m));
        let c = self.ctl.command(&m);
        let _ = self.guard.offer_pressure(c.pressure, m.time);
        let _ = self.guard.offer_motor(c.motor_torque, m.time);
        let d = self.guard.decide();
        self.plant
            .write(&Command {
                pressure: if d.valve { d.command.pressure } else { 0.0 },
                motor_torque: if d.driver {
                    d.command.motor_torque
                } else {
                    0.0
                },
            })
            .unwrap();
        self.plant.advance(self.model.dt).unwrap();
        let (theta, rate, _) = self.plant.true_state();
        let (lo, hi) = (
            self.safety.angle_min - self.safety.range_fault_margin,
            self.safety.angle_max + self.safety.range_fault_margin,
        );
        if let Some(f) = self.guard.fault() {
            self.break_with(format!("fault latched at t = {:.3} s: {f}", self.t));
        } else if !(lo..=hi).contains(&theta) {
            self.break_with(format!(
                "the joint at {theta:.3} rad at t = {:.3} s",
                self.t
            ));
        } else if self.quiet && rate.abs() > SPEED_AFTER {
            self.break_with(format!(
                "{rate:.3} rad/s at t = {:.3} s, after a goal's end",
                self.t
            ));
        }
    }

    fn run_for(&mut self, seconds: f64) {
        let until = self.t + seconds;
        while self.t < until && self.broken.is_none() {
            self.step();
        }
    }

    /// Sends a plan, to take over at its start.
    fn send(&mut self, plan: PlannedTrajectory, swing: Option<SwingParams>) {
        self.ctl.offer(plan.clone());
        self.sent.push((plan, swing));
        if self.sent.len() > 4 {
            self.sent.remove(0);
        }
    }

    fn measured(&mut self) -> State {
        let m = self.plant.read().unwrap();
        State::new(m.theta, m.theta_dot, m.pam_torque.max(0.0))
    }

    /// The goal, as the planner admits and plans it; `None` when it is refused.
    fn goal(&mut self, task: Task) -> Option<PlannedTrajectory> {
        let (preset, o) = match task {
            Task::Swing {
                frequency,
                amplitude,
                offset,
                duration,
            } => (
                "paper-deg",
                Overrides {
                    frequency: Some(frequency),
                    amplitude: Some(amplitude),
                    offset: Some(offset),
                    duration: Some(duration),
                    ..Default::default()
                },
            ),
            Task::SwingUp { target, duration } => (
                "paper-swing-up",
                Overrides {
                    target_angle: Some(target),
                    duration: Some(duration),
                    ..Default::default()
                },
            ),
        };
        let preset = Preset::builtin(preset).unwrap();
        let spec = preset.to_spec(&o).ok()?;
        self.envelope
            .check(
                &spec.executed_from(State::zeros(), self.phases),
                &self.model,
            )
            .ok()?;
        let t_s = self.t + LEAD;
        let measured = self.measured();
        let plans: Vec<&PlannedTrajectory> = self.sent.iter().map(|(p, _)| p).collect();
        let x0 = predicted_state(
            &plans,
            t_s,
            measured,
            self.t,
            &HybridDynamics::new(&self.model),
        );
        let spec = spec.executed_from(x0, self.phases);
        let p = plan(&self.model, &spec, &preset.solver, |_| {}).ok()?;
        let angles: Vec<f64> = p.solution.states.iter().map(|x| x[0]).collect();
        self.envelope.check_plan(&angles, p.dt).ok()?;
        self.next_id += 1;
        let executable = p.executable(self.next_id, t_s);
        self.send(executable.clone(), spec.kind.swing());
        Some(executable)
    }

    /// A cancel or `~/stop`: the controlled end of what runs, as the planner plans it.
    fn stop(&mut self) -> Option<PlannedTrajectory> {
        let preset = Preset::builtin("paper-deg").unwrap();
        let base = preset.to_spec(&Overrides::default()).unwrap();
        let t_s = self.t + LEAD;
        let measured = self.measured();
        let running: Vec<(&PlannedTrajectory, Option<SwingParams>)> =
            self.sent.iter().map(|(p, s)| (p, *s)).collect();
        let spec = stop_task(
            &running,
            t_s,
            (measured, self.t),
            &HybridDynamics::new(&self.model),
            base.weights,
            base.motor_limit,
            &self.phases,
        )?;
        let p = plan(&self.model, &spec, &preset.solver, |_| {}).unwrap();
        self.next_id += 1;
        let executable = p.executable(self.next_id, t_s);
        self.send(executable.clone(), None);
        Some(executable)
    }

    /// Runs `last` (the goal's last plan) to its end, then until the arm is held or at rest
    /// where it left it; an invariant broken otherwise. Then the arm is quiet until the next
    /// goal.
    fn finish(&mut self, last: &PlannedTrajectory) {
        let end = last.end();
        self.run_for(end - self.t);
        let held = last.states.last().map_or(0.0, |x| x[0]);
        let deadline = end + SETTLE_TIMEOUT;
        while self.broken.is_none() && !self.rest.at_rest_near(held, 0.1) {
            if self.t > deadline {
                let (theta, rate, _) = self.plant.true_state();
                self.break_with(format!(
                    "not held or at rest {SETTLE_TIMEOUT} s after its plan: at {theta:.3} rad, \
                     {rate:.3} rad/s (the plan left it at {held:.3} rad)"
                ));
            }
            self.step();
        }
        self.quiet = true;
        self.run_for(1.0);
    }
}

fn snapshot(m: &pe_hybrid::plant::Measurement) -> SensorSnapshot {
    SensorSnapshot {
        time: m.time,
        theta: m.theta,
        theta_dot: m.theta_dot,
        ..SensorSnapshot::default()
    }
}

/// Runs `goals` in order; the first invariant broken, if any.
fn run(goals: &[(Task, Ending)]) -> Result<(usize, usize), String> {
    let mut rig = Rig::new();
    let (mut admitted, mut refused) = (0, 0);
    let mut i = 0;
    let mut pending: Option<PlannedTrajectory> = None;
    while i < goals.len() {
        let (task, ending) = goals[i];
        let Some(plan) = rig.goal(task) else {
            refused += 1;
            // A refused goal leaves what ran before it to end as it would have.
            if let Some(p) = pending.take() {
                rig.finish(&p);
            }
            i += 1;
            continue;
        };
        admitted += 1;
        rig.quiet = false;
        pending = None;
        match ending {
            Ending::ToTheEnd => rig.finish(&plan),
            Ending::CanceledAfter(s) => {
                rig.run_for(s.min(plan.end() - rig.t));
                match rig.stop() {
                    Some(stop) => rig.finish(&stop),
                    None => rig.finish(&plan),
                }
            }
            Ending::PreemptedAfter(s) => {
                rig.run_for(s.min(plan.end() - rig.t));
                // The next goal takes over from where the arm will be; the last one runs to
                // its end.
                pending = Some(plan);
            }
        }
        if let Some(why) = rig.broken.take() {
            return Err(format!("goal {i} ({task:?}, {ending:?}): {why}"));
        }
        i += 1;
    }
    if let Some(p) = pending.take() {
        rig.finish(&p);
    }
    match rig.broken {
        Some(why) => Err(format!("after the last goal: {why}")),
        None => Ok((admitted, refused)),
    }
}

#[test]
fn random_goals_never_take_the_arm_out_of_its_range_nor_leave_it_to_fall() {
    let config = Config {
        cases: 40,
        failure_persistence: None,
        ..Config::default()
    };
    // Seeded: the same sequences on every run.
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]);
    let mut runner = TestRunner::new_with_rng(config, rng);
    let counts = std::cell::Cell::new((0, 0));
    let goals = proptest::collection::vec((task(), ending()), 1..4);
    let result = runner.run(&goals, |goals| {
        let (a, r) = run(&goals).map_err(TestCaseError::fail)?;
        let (sa, sr) = counts.get();
        counts.set((sa + a, sr + r));
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let (admitted, refused) = counts.get();
    println!("{admitted} goals admitted and run, {refused} refused");
    assert!(admitted >= 8, "only {admitted} goals were admitted");
    assert!(refused >= 3, "only {refused} goals were refused");
}

/// The report's first case: a swing-up to 2.72 rad, not the upright, is admitted, ends there
/// and is held (before, the controllers went safe at the plan's end and the arm fell to
/// -127 degrees).
#[test]
fn a_swing_up_to_an_angle_short_of_the_upright_is_held_there() {
    let goals = [(
        Task::SwingUp {
            target: 2.72,
            duration: 5.0,
        },
        Ending::ToTheEnd,
    )];
    assert_eq!(run(&goals), Ok((1, 0)));
}

/// An arm that moves with nothing planned (released by a fault, pushed, dropped), the
/// controllers idle and sending zero torque: the safety layer brakes it before either end
/// of its range, from any state inside the range, at up to 7 rad/s (the swing-up's
/// fastest), from which its brake can still stop it there, for the test arm's range and for
/// a knee's, [-0.1, 2.5] rad.
#[test]
fn an_arm_moving_with_nothing_planned_is_braked_before_the_ends_of_its_range() {
    let mut runner = TestRunner::new_with_rng(
        Config {
            cases: 300,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[11; 32]),
    );
    let knee = SafetyConfig {
        angle_min: -0.1,
        angle_max: 2.5,
        ..SafetyConfig::default()
    };
    let cases = (0.0f64..1.0, -7.0f64..7.0, prop::bool::ANY);
    let result = runner.run(&cases, |(at, rate, narrow)| {
        let safety = if narrow { knee } else { SafetyConfig::default() };
        let model = ModelParams::default();
        let (lo, hi) = (safety.angle_min, safety.angle_max);
        let theta = lo + 0.05 + at * (hi - lo - 0.1);
        // The brake's reach, as the guard reckons it: against gravity at the end it moves to.
        let edge = if rate > 0.0 { hi } else { lo };
        let gravity_out = (-model.mgl() * edge.sin() * rate.signum()).max(0.0);
        let decel = (safety.brake_torque - gravity_out) / model.arm.inertia;
        prop_assume!(rate * rate / (2.0 * decel) <= (edge - theta).abs() - 0.02);
        let arb = Arbitration {
            period: model.dt,
            command_timeout_periods: 3,
            safe_together: true,
            pressure_range: (model.pam.regulator_min, model.pam.regulator_max),
            motor_range: 300.0,
            inertia: model.arm.inertia,
            mgl: model.mgl(),
        };
        let mut guard = Guard::new(safety, arb);
        let config = SimConfig {
            initial_angle: theta,
            initial_velocity: rate,
            ..SimConfig::default()
        };
        let mut plant = SimPlant::new(&model, &config);
        let m = plant.read().unwrap();
        guard.sensor(0.0, &snapshot(&m));
        guard.activate(0.0).unwrap();
        for _ in 0..1250 {
            let m = plant.read().unwrap();
            guard.sensor(m.time, &snapshot(&m));
            let _ = guard.offer_pressure(0.0, m.time);
            let _ = guard.offer_motor(0.0, m.time);
            let d = guard.decide();
            plant
                .write(&Command {
                    pressure: 0.0,
                    motor_torque: if d.driver { d.command.motor_torque } else { 0.0 },
                })
                .unwrap();
            plant.advance(model.dt).unwrap();
            let (th, _, _) = plant.true_state();
            prop_assert!(
                guard.fault().is_none() && (lo - safety.range_fault_margin..=hi + safety.range_fault_margin).contains(&th),
                "from {theta:.3} rad at {rate:.3} rad/s in [{lo}, {hi}]: at {th:.3} rad, fault {:?}",
                guard.fault()
            );
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
}
