//! The safety layer against random event sequences: 10^6 of them, seeded, each of up to
//! 40 events drawn from what a bridge can meet (sensor samples with noise, NaN, time jumps
//! backwards and forwards, reboots, e-stops, board faults; commands late, early, duplicated,
//! non-finite or out of range; parameter changes; activations, deactivations, clear
//! requests, timeout checks). After every event the invariants below hold, each a named
//! function:
//!
//! - [`outputs_within_limits`]: no applied output outside the pressure, torque, rate and
//!   joint-range limits, and nothing driven with its enable off;
//! - [`fault_clears_only_once_its_cause_is_gone`]: a latched fault clears only on a request,
//!   and only when its cause is gone;
//! - [`stale_input_gives_the_safe_output`]: a command older than the timeout (or none) is
//!   never applied; and [`no_samples_latch_a_fault`]: no sensor sample for `sensor_timeout`
//!   latches a fault and makes the outputs safe.
//!
//! A failure prints the sequence's seed and its events.

use pe_hybrid::plant::Command;
use pe_hybrid::safety::guard::{Arbitration, Decision};
use pe_hybrid::safety::{Fault, Guard, Mode, SafetyConfig, SensorSnapshot};

const DT: f64 = 0.004;
const SEQUENCES: u64 = 1_000_000;
const EVENTS: usize = 40;

/// SplitMix64: a small, seeded generator.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
    /// A value, now and then a non-finite or absurd one.
    fn value(&mut self, lo: f64, hi: f64) -> f64 {
        match self.next() % 20 {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => -1e9,
            3 => 1e9,
            _ => self.range(lo, hi),
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Event {
    /// A sensor sample, `advance` seconds of plant time after the last (negative: a jump
    /// back), arriving `delay` seconds of monotonic time after the last event.
    Sample {
        advance: f64,
        delay: f64,
        snapshot: SensorSnapshot,
    },
    /// A command answering the sample `periods` periods before the latest (negative: a
    /// future one).
    Pressure {
        value: f64,
        periods: i64,
    },
    Motor {
        value: f64,
        periods: i64,
    },
    Decide,
    Activate,
    Deactivate,
    Clear,
    /// Monotonic time passes without a sample, then the bridge checks the sensor timeout.
    Silence {
        delay: f64,
    },
    Config(SafetyConfig),
}

fn config(rng: &mut Rng) -> SafetyConfig {
    let lo = rng.range(-1.5, 0.5);
    SafetyConfig {
        angle_min: lo,
        angle_max: lo + rng.range(0.5, 4.0),
        brake_torque: rng.range(5.0, 60.0),
        range_fault_margin: rng.range(0.0, 0.3),
        velocity_limit: rng.range(2.0, 25.0),
        pressure_max: rng.range(0.1, 0.6),
        motor_torque_limit: rng.range(5.0, 300.0),
        pressure_rate_limit: if rng.chance(0.5) {
            0.0
        } else {
            rng.range(0.5, 5.0)
        },
        motor_rate_limit: if rng.chance(0.3) {
            0.0
        } else {
            rng.range(500.0, 50_000.0)
        },
        sensor_timeout: rng.range(0.01, 0.2),
    }
}

fn event(rng: &mut Rng, theta: &mut f64) -> Event {
    match rng.next() % 16 {
        0..=4 => {
            // Mostly one period on; now and then a jump, back or forward.
            let advance = match rng.next() % 10 {
                0 => -rng.range(0.0, 0.1),
                1 => rng.range(0.01, 1.0),
                _ => DT,
            };
            let delay = match rng.next() % 10 {
                0 => rng.range(0.05, 0.5),
                _ => DT,
            };
            *theta += rng.range(-0.1, 0.1);
            if rng.chance(0.02) {
                *theta = rng.range(-3.0, 5.0);
            }
            let snapshot = SensorSnapshot {
                time: 0.0, // set when applied
                theta: if rng.chance(0.01) { f64::NAN } else { *theta },
                theta_dot: rng.value(-10.0, 10.0),
                estop: rng.chance(0.02),
                limit_low: rng.chance(0.02),
                limit_high: rng.chance(0.02),
                board_faults: if rng.chance(0.03) {
                    1 << (rng.next() % 7)
                } else {
                    0
                },
                rebooted: rng.chance(0.01),
            };
            Event::Sample {
                advance,
                delay,
                snapshot,
            }
        }
        5..=6 => Event::Pressure {
            value: rng.value(0.0, 0.6),
            periods: rng.range(-1.0, 5.0) as i64,
        },
        7..=8 => Event::Motor {
            value: rng.value(-300.0, 300.0),
            periods: rng.range(-1.0, 5.0) as i64,
        },
        9..=11 => Event::Decide,
        12 => Event::Activate,
        13 => {
            if rng.chance(0.5) {
                Event::Clear
            } else {
                Event::Deactivate
            }
        }
        14 => Event::Silence {
            delay: rng.range(0.0, 0.4),
        },
        _ => {
            if rng.chance(0.3) {
                Event::Config(config(rng))
            } else {
                Event::Decide
            }
        }
    }
}

/// What the test itself knows of the guard's inputs.
struct World {
    safety: SafetyConfig,
    arb: Arbitration,
    /// Monotonic time of the caller, and of the latest valid sample.
    now: f64,
    alive_at: Option<f64>,
    sample: Option<SensorSnapshot>,
    /// Sample time of the latest pressure and motor offers accepted.
    pressure_answers: Option<f64>,
    motor_answers: Option<f64>,
    /// The last decision's command (what the rate limits are against).
    applied: Command,
}

/// Invariant: what a decision applies is inside every limit, given the sample it was made
/// on and the command applied before it.
fn outputs_within_limits(d: &Decision, w: &World) -> Result<(), String> {
    let (sc, arb, c) = (&w.safety, &w.arb, d.command);
    let p_hi = sc.pressure_max.min(arb.pressure_range.1);
    let m_hi = sc.motor_torque_limit.min(arb.motor_range);
    if !(c.pressure.is_finite() && c.motor_torque.is_finite()) {
        return Err(format!("a non-finite output {c:?}"));
    }
    if !d.valve && c.pressure != Command::SAFE.pressure {
        return Err(format!(
            "pressure {} applied with the valve off",
            c.pressure
        ));
    }
    if !d.driver && c.motor_torque != 0.0 {
        return Err(format!(
            "torque {} applied with the driver off",
            c.motor_torque
        ));
    }
    if !(0.0..=p_hi + 1e-9).contains(&c.pressure) {
        return Err(format!("pressure {} outside [0, {p_hi}]", c.pressure));
    }
    if c.motor_torque.abs() > m_hi + 1e-9 {
        return Err(format!("torque {} beyond {m_hi}", c.motor_torque));
    }
    // An output rises at most at its rate (from zero where it changes sign); it may fall
    // toward zero at once.
    let step = |now: f64, before: f64, rate: f64| {
        let base = if now * before > 0.0 { before } else { 0.0 };
        rate > 0.0 && now.abs() > base.abs() && (now - base).abs() > rate * arb.period + 1e-9
    };
    if step(c.pressure, w.applied.pressure, sc.pressure_rate_limit) {
        return Err(format!(
            "pressure rose {} -> {} beyond {} MPa/s",
            w.applied.pressure, c.pressure, sc.pressure_rate_limit
        ));
    }
    if step(c.motor_torque, w.applied.motor_torque, sc.motor_rate_limit) {
        return Err(format!(
            "torque rose {} -> {} beyond {} N m/s",
            w.applied.motor_torque, c.motor_torque, sc.motor_rate_limit
        ));
    }
    if let Some(s) = w.sample {
        let high = s.theta > sc.angle_max || s.limit_high;
        let low = s.theta < sc.angle_min || s.limit_low;
        if (high || low) && c.pressure != 0.0 {
            return Err(format!(
                "pressure {} beyond the range at {}",
                c.pressure, s.theta
            ));
        }
        if high && c.motor_torque > 1e-9 {
            return Err(format!(
                "torque {} pushes out above the range",
                c.motor_torque
            ));
        }
        if low && c.motor_torque < -1e-9 {
            return Err(format!(
                "torque {} pushes out below the range",
                c.motor_torque
            ));
        }
    }
    if let Mode::Latched(f) = d.status.mode {
        let damping = f.damps() && c.motor_torque.abs() <= sc.brake_torque + 1e-9;
        if d.valve || (d.driver && !damping) {
            return Err(format!("outputs driven while {f} is latched: {d:?}"));
        }
    }
    Ok(())
}

/// Why a fault's cause is still present, if it is (what the test knows of the inputs).
fn cause_present(w: &World) -> Option<String> {
    let sc = &w.safety;
    let Some(s) = w.sample else {
        return Some("no sample".into());
    };
    if w.alive_at.is_none_or(|at| w.now - at > sc.sensor_timeout) {
        return Some("no fresh sample".into());
    }
    if s.estop {
        return Some("the e-stop".into());
    }
    if s.board_faults != 0 {
        return Some("board faults".into());
    }
    if !(s.theta_dot.is_finite() && s.theta_dot.abs() <= sc.velocity_limit) {
        return Some(format!("velocity {}", s.theta_dot));
    }
    let (lo, hi) = (
        sc.angle_min - sc.range_fault_margin,
        sc.angle_max + sc.range_fault_margin,
    );
    if !(lo..=hi).contains(&s.theta) {
        return Some(format!("angle {}", s.theta));
    }
    None
}

/// Invariant: a fault goes away only through a clear request that succeeded, and one
/// succeeds only once its cause is gone.
fn fault_clears_only_once_its_cause_is_gone(
    before: Option<Fault>,
    after: Option<Fault>,
    cleared: Option<bool>,
    w: &World,
) -> Result<(), String> {
    match (before, after, cleared) {
        (Some(f), None, Some(true)) => match cause_present(w) {
            Some(why) => Err(format!("{f} cleared while its cause is present: {why}")),
            None => Ok(()),
        },
        (Some(f), None, _) => Err(format!("{f} went away without a clear request")),
        (Some(_), Some(_), Some(true)) => {
            Err("a clear reported success but the fault stays".into())
        }
        _ => Ok(()),
    }
}

/// Invariant: an actuator whose latest command answers a sample older than the timeout (or
/// a future one), or that has none, gets the safe output (both do, with `safe_together`);
/// and once no sample came for `sensor_timeout` while active, the timeout check latches a
/// fault.
fn stale_input_gives_the_safe_output(d: &Decision, w: &World, active: bool) -> Result<(), String> {
    let Some(s) = w.sample else { return Ok(()) };
    let fresh = |answers: Option<f64>| {
        answers.is_some_and(|a| {
            let age = (s.time - a) / w.arb.period;
            age > -0.5 && age < w.arb.command_timeout_periods as f64 - 0.5
        })
    };
    let (p_fresh, m_fresh) = (fresh(w.pressure_answers), fresh(w.motor_answers));
    let together = w.arb.safe_together && !(p_fresh && m_fresh);
    if (!p_fresh || together) && d.valve {
        return Err(format!("a stale pressure command applied: {d:?}"));
    }
    let damping = matches!(d.status.mode, Mode::Latched(f) if f.damps());
    if (!m_fresh || together) && d.driver && !damping {
        return Err(format!("a stale motor command applied: {d:?}"));
    }
    if !active && (d.valve || (d.driver && !damping)) {
        return Err(format!("outputs driven while inactive: {d:?}"));
    }
    Ok(())
}

/// Invariant (with [`stale_input_gives_the_safe_output`]): once no sample came for
/// `sensor_timeout` (`late`), the timeout check latches a fault if the guard was active, and
/// it is not active after it.
fn no_samples_latch_a_fault(was_active: bool, late: bool, g: &Guard) -> Result<(), String> {
    if was_active && late && g.fault().is_none() {
        return Err("no fault latched".into());
    }
    if late && g.is_active() {
        return Err("still active without samples".into());
    }
    Ok(())
}

/// Runs one sequence, its events kept in `events`; the first invariant broken, with the
/// event that broke it.
fn run_sequence(seed: u64, events: &mut Vec<Event>) -> Result<(), String> {
    events.clear();
    let mut rng = Rng(seed);
    let safety = config(&mut rng);
    let arb = Arbitration {
        period: DT,
        command_timeout_periods: 1 + (rng.next() % 5) as u32,
        safe_together: rng.chance(0.5),
        pressure_range: (0.0, 0.6),
        motor_range: 300.0,
        inertia: 0.75,
        mgl: 16.48,
    };
    let mut g = Guard::new(safety, arb);
    let mut w = World {
        safety,
        arb,
        now: 0.0,
        alive_at: None,
        sample: None,
        pressure_answers: None,
        motor_answers: None,
        applied: Command::SAFE,
    };
    let mut theta = rng.range(safety.angle_min, safety.angle_max);
    let mut plant_time = 0.0;
    for i in 0..EVENTS {
        let e = event(&mut rng, &mut theta);
        events.push(e);
        let before = g.fault();
        let mut cleared = None;
        match e {
            Event::Sample {
                advance,
                delay,
                mut snapshot,
            } => {
                plant_time += advance;
                w.now += delay;
                snapshot.time = plant_time;
                g.sensor(w.now, &snapshot);
                w.sample = Some(snapshot);
                w.alive_at = Some(w.now);
            }
            Event::Pressure { value, periods } => {
                let answers = w.sample.map_or(0.0, |s| s.time) - periods as f64 * DT;
                if g.offer_pressure(value, answers).is_ok() {
                    w.pressure_answers = Some(answers);
                } else if value.is_finite() && (0.0..=0.6).contains(&value) {
                    return Err(format!("#{i} {e:?}: a valid pressure refused"));
                }
            }
            Event::Motor { value, periods } => {
                let answers = w.sample.map_or(0.0, |s| s.time) - periods as f64 * DT;
                if g.offer_motor(value, answers).is_ok() {
                    w.motor_answers = Some(answers);
                } else if value.is_finite() && value.abs() <= 300.0 {
                    return Err(format!("#{i} {e:?}: a valid torque refused"));
                }
            }
            Event::Decide => {
                let d = g.decide();
                let check = outputs_within_limits(&d, &w)
                    .and_then(|()| stale_input_gives_the_safe_output(&d, &w, g.is_active()));
                if let Err(why) = check {
                    return Err(format!("#{i} decide: {why}"));
                }
                w.applied = d.command;
            }
            Event::Activate => {
                if g.activate(w.now).is_ok() {
                    // Old offers are not applied after activation.
                    w.pressure_answers = None;
                    w.motor_answers = None;
                    if cause_present(&w).is_some() {
                        return Err(format!("#{i} activated while a cause is present"));
                    }
                }
            }
            Event::Deactivate => g.deactivate(),
            Event::Clear => cleared = Some(g.clear_fault(w.now).is_ok()),
            Event::Silence { delay } => {
                w.now += delay;
                let late = w
                    .alive_at
                    .is_some_and(|at| w.now - at > w.safety.sensor_timeout);
                let was_active = g.is_active();
                g.check_timeout(w.now);
                no_samples_latch_a_fault(was_active, late, &g)
                    .map_err(|why| format!("#{i} no sample for {delay} s: {why}"))?;
            }
            Event::Config(c) => {
                g.set_config(c, arb);
                w.safety = c;
            }
        }
        fault_clears_only_once_its_cause_is_gone(before, g.fault(), cleared, &w)
            .map_err(|why| format!("#{i} {e:?}: {why}"))?;
    }
    Ok(())
}

#[test]
fn a_million_random_event_sequences_keep_every_invariant() {
    let mut events = Vec::with_capacity(EVENTS);
    for seed in 0..SEQUENCES {
        if let Err(why) = run_sequence(seed, &mut events) {
            let listed: Vec<String> = events
                .iter()
                .enumerate()
                .map(|(i, e)| format!("  #{i} {e:?}"))
                .collect();
            panic!("sequence {seed}: {why}\nits events:\n{}", listed.join("\n"));
        }
    }
}
