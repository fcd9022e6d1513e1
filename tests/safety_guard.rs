//! The bridge's safety layer, table by table: arbitration, limits, the joint-angle rule, rate
//! limits, latched faults, activation. Time is an input; no clock, no I/O.

use pe_hybrid::plant::Command;
use pe_hybrid::safety::guard::Arbitration;
use pe_hybrid::safety::{Fault, Guard, Limited, Mode, SafetyConfig, SensorSnapshot};

const DT: f64 = 0.004;

fn arb() -> Arbitration {
    Arbitration {
        period: DT,
        command_timeout_periods: 3,
        safe_together: true,
        pressure_range: (0.0, 0.6),
        motor_range: 300.0,
        inertia: 0.75,
        mgl: 16.4808,
    }
}

fn no_rate() -> SafetyConfig {
    SafetyConfig {
        pressure_rate_limit: 0.0,
        motor_rate_limit: 0.0,
        ..SafetyConfig::default()
    }
}

fn sample(step: i64, theta: f64) -> SensorSnapshot {
    SensorSnapshot {
        time: step as f64 * DT,
        theta,
        ..SensorSnapshot::default()
    }
}

/// A guard that is active at step 0, sample at theta = 0.
fn active(safety: SafetyConfig, arb: Arbitration) -> Guard {
    let mut g = Guard::new(safety, arb);
    g.sensor(0.0, &sample(0, 0.0));
    g.activate(0.0).unwrap();
    g
}

#[test]
fn freshness_and_safe_together() {
    // (step of the sample, step the pressure answers, step the motor answers, safe_together)
    //  -> (pressure applied?, motor applied?, mode)
    type Row = (i64, Option<i64>, Option<i64>, bool, bool, bool, Mode);
    let stale = |p, m| Mode::Stale {
        pressure: p,
        motor: m,
        both_safe: true,
    };
    let alone = |p, m| Mode::Stale {
        pressure: p,
        motor: m,
        both_safe: false,
    };
    let rows: [Row; 9] = [
        (10, Some(10), Some(10), true, true, true, Mode::Running),
        (10, Some(8), Some(9), true, true, true, Mode::Running), // 2 periods old: fresh
        (
            10,
            Some(7),
            Some(10),
            true,
            false,
            false,
            stale(true, false),
        ), // 3 old: stale
        (
            10,
            Some(7),
            Some(10),
            false,
            false,
            true,
            alone(true, false),
        ),
        (
            10,
            Some(10),
            Some(7),
            false,
            true,
            false,
            alone(false, true),
        ),
        (
            10,
            Some(11),
            Some(10),
            true,
            false,
            false,
            stale(true, false),
        ), // a future one
        (10, None, Some(10), true, false, false, stale(true, false)),
        (10, None, None, false, false, false, Mode::Awaiting), // none since activation
        (10, Some(10), None, false, true, false, alone(false, true)),
    ];
    for (i, (at, p, m, together, p_on, m_on, mode)) in rows.into_iter().enumerate() {
        let mut g = active(
            no_rate(),
            Arbitration {
                safe_together: together,
                ..arb()
            },
        );
        if let Some(s) = p {
            g.offer_pressure(0.3, s as f64 * DT).unwrap();
        }
        if let Some(s) = m {
            g.offer_motor(10.0, s as f64 * DT).unwrap();
        }
        g.sensor(at as f64 * DT, &sample(at, 0.5));
        let d = g.decide();
        assert_eq!(d.status.mode, mode, "row {i}");
        assert_eq!(d.valve, p_on, "row {i}");
        assert_eq!(d.driver, m_on, "row {i}");
        assert_eq!(d.command.pressure, if p_on { 0.3 } else { 0.0 }, "row {i}");
        assert_eq!(
            d.command.motor_torque,
            if m_on { 10.0 } else { 0.0 },
            "row {i}"
        );
    }
}

#[test]
fn refusals_name_the_value_and_are_never_applied() {
    let mut g = active(no_rate(), arb());
    for (p, ok) in [(0.3, true), (f64::NAN, false), (0.61, false), (-0.1, false)] {
        assert_eq!(g.offer_pressure(p, 0.0).is_ok(), ok, "pressure {p}");
    }
    for (m, ok) in [(-300.0, true), (f64::INFINITY, false), (300.5, false)] {
        assert_eq!(g.offer_motor(m, 0.0).is_ok(), ok, "motor {m}");
    }
    let e = g.offer_motor(301.0, 0.0).unwrap_err().to_string();
    assert!(e.contains("301") && e.contains("300"), "{e}");
    let d = g.decide();
    // The last accepted ones are applied; the refusals are reported once.
    assert_eq!(d.command.pressure, 0.3);
    assert_eq!(d.command.motor_torque, -300.0);
    assert!(d.status.refused_pressure && d.status.refused_motor);
    assert!(d.status.to_string().contains("rejected pressure command"));
    assert_eq!(g.counters.refused, 6);
    let d = g.decide();
    assert!(!d.status.refused_pressure && !d.status.refused_motor);
}

#[test]
fn limits_clamp_and_say_so() {
    // (pressure_max, torque limit, offered p, offered m) -> (applied p, applied m, bits)
    let rows = [
        (0.6, 300.0, 0.5, 100.0, 0.5, 100.0, 0),
        (
            0.4,
            300.0,
            0.5,
            100.0,
            0.4,
            100.0,
            Limited::PRESSURE_CLAMPED,
        ),
        (0.6, 30.0, 0.5, -100.0, 0.5, -30.0, Limited::MOTOR_CLAMPED),
        (
            0.2,
            30.0,
            0.5,
            100.0,
            0.2,
            30.0,
            Limited::PRESSURE_CLAMPED | Limited::MOTOR_CLAMPED,
        ),
    ];
    for (i, (pmax, mmax, p, m, pa, ma, bits)) in rows.into_iter().enumerate() {
        let mut g = active(
            SafetyConfig {
                pressure_max: pmax,
                motor_torque_limit: mmax,
                ..no_rate()
            },
            arb(),
        );
        g.offer_pressure(p, 0.0).unwrap();
        g.offer_motor(m, 0.0).unwrap();
        let d = g.decide();
        assert_eq!(
            (d.command.pressure, d.command.motor_torque),
            (pa, ma),
            "row {i}"
        );
        assert_eq!(d.status.limited, Limited(bits), "row {i}");
        assert_eq!(d.status.level() as u8, u8::from(bits != 0), "row {i}");
    }
}

#[test]
fn beyond_the_joint_limits_the_pam_vents_and_the_motor_only_pushes_back() {
    // (theta, limit switches (low, high), offered torque) -> (applied torque, bit)
    let rows = [
        (0.0, (false, false), 50.0, 50.0, 0),
        (4.1, (false, false), 50.0, 0.0, Limited::ABOVE_ANGLE_MAX),
        (4.1, (false, false), -50.0, -50.0, Limited::ABOVE_ANGLE_MAX),
        (-1.7, (false, false), -50.0, 0.0, Limited::BELOW_ANGLE_MIN),
        (-1.7, (false, false), 50.0, 50.0, Limited::BELOW_ANGLE_MIN),
        (1.0, (false, true), 50.0, 0.0, Limited::LIMIT_SWITCH),
        (1.0, (true, false), -50.0, 0.0, Limited::LIMIT_SWITCH),
    ];
    // A range of [-1.6, 4.0] with a fault only far beyond it: this table is the rule beyond
    // the ends, not the braking before them nor the fault past them.
    let safety = SafetyConfig {
        angle_min: -1.6,
        angle_max: 4.0,
        range_fault_margin: 1.0,
        ..no_rate()
    };
    for (i, (theta, (lo, hi), m, ma, bit)) in rows.into_iter().enumerate() {
        let mut g = active(safety, arb());
        g.offer_pressure(0.3, DT).unwrap();
        g.offer_motor(m, DT).unwrap();
        g.sensor(
            DT,
            &SensorSnapshot {
                limit_low: lo,
                limit_high: hi,
                ..sample(1, theta)
            },
        );
        let d = g.decide();
        let vented = bit != 0;
        assert_eq!(
            d.command.pressure,
            if vented { 0.0 } else { 0.3 },
            "row {i}"
        );
        assert_eq!(d.command.motor_torque, ma, "row {i}");
        assert_eq!(d.status.limited, Limited(bit), "row {i}");
    }
}

#[test]
fn moving_toward_an_end_of_the_range_the_motor_brakes_in_time() {
    // The default range [-1.0, pi + 0.3], brake_torque 30 N m, m g l 16.48 N m, I 0.75.
    // (theta, theta_dot, offered torque) -> (applied torque, PAM kept, braking)
    let rows = [
        // 0.44 rad from the top end at 5 rad/s: 0.37 rad to stop (gravity pushes out there).
        (3.0, 5.0, 10.0, 10.0, true, false),
        (3.1, 5.0, 10.0, -30.0, false, true),
        // A command that brakes harder already is kept.
        (3.1, 5.0, -100.0, -100.0, false, true),
        (-0.85, -4.0, 80.0, 80.0, true, true),
        // Moving away from the end it is near: nothing to brake.
        (3.3, -5.0, 10.0, 10.0, true, false),
        // Toward the lower end gravity helps, and the PAM's pull too (it is kept).
        (-0.6, -4.0, -10.0, -10.0, true, false),
        (-0.85, -4.0, -10.0, 30.0, true, true),
        // Slow, close to the end: 0.1 rad to stop at 1 rad/s would be more than left.
        (3.43, 1.0, 5.0, -30.0, false, true),
        (3.3, 0.5, 5.0, 5.0, true, false),
    ];
    for (i, (theta, rate, m, applied, pam, braking)) in rows.into_iter().enumerate() {
        let mut g = active(no_rate(), arb());
        g.offer_pressure(0.3, DT).unwrap();
        g.offer_motor(m, DT).unwrap();
        g.sensor(
            DT,
            &SensorSnapshot {
                theta_dot: rate,
                ..sample(1, theta)
            },
        );
        let d = g.decide();
        assert!(
            (d.command.motor_torque - applied).abs() < 1e-9,
            "row {i}: {d:?}"
        );
        assert_eq!(d.command.pressure, if pam { 0.3 } else { 0.0 }, "row {i}");
        assert_eq!(d.status.limited.has(Limited::BRAKING), braking, "row {i}");
        assert!(d.driver, "row {i}");
    }
}

#[test]
fn past_the_range_a_fault_latches_and_the_motor_damps_never_pushing_out() {
    let safety = no_rate();
    let (lo, hi) = (safety.angle_min, safety.angle_max);
    let beyond = hi + safety.range_fault_margin + 0.01;
    let mut g = active(safety, arb());
    g.offer_pressure(0.3, DT).unwrap();
    g.offer_motor(10.0, DT).unwrap();
    // Still inside the margin: the angle rule, no fault.
    g.sensor(
        DT,
        &SensorSnapshot {
            theta_dot: 1.0,
            ..sample(1, hi + 0.05)
        },
    );
    assert!(g.fault().is_none());
    // Past it: latched; the PAM vents, the driver stays on and damps the motion.
    g.sensor(
        2.0 * DT,
        &SensorSnapshot {
            theta_dot: 2.0,
            ..sample(2, beyond)
        },
    );
    assert_eq!(g.fault(), Some(Fault::JointRange));
    let d = g.decide();
    assert_eq!(d.status.mode, Mode::Latched(Fault::JointRange));
    assert!(d.driver && !d.valve, "{d:?}");
    assert_eq!(d.command.pressure, 0.0);
    assert_eq!(d.command.motor_torque, -30.0, "damping within brake_torque");
    // Coming back down, above the range: the damping would push up, out: none.
    g.sensor(
        3.0 * DT,
        &SensorSnapshot {
            theta_dot: -2.0,
            ..sample(3, hi + 0.05)
        },
    );
    assert_eq!(g.decide().command.motor_torque, 0.0);
    // Below the range, falling further: damped upward.
    let mut g = active(safety, arb());
    g.sensor(
        DT,
        &SensorSnapshot {
            theta_dot: -0.5,
            ..sample(1, lo - 0.2)
        },
    );
    let d = g.decide();
    assert_eq!(d.status.mode, Mode::Latched(Fault::JointRange));
    assert!((d.command.motor_torque - 10.0).abs() < 1e-9, "{d:?}");
    // A fault that switches the actuators off replaces the one that damps: an e-stop, a
    // board fault, lost samples.
    for (i, fault) in [Fault::EStop, Fault::Board(0x4), Fault::SensorTimeout]
        .into_iter()
        .enumerate()
    {
        let mut h = active(safety, arb());
        h.sensor(DT, &sample(1, lo - 0.2));
        assert_eq!(h.fault(), Some(Fault::JointRange));
        let t = 2.0 * DT;
        match fault {
            Fault::EStop => h.sensor(
                t,
                &SensorSnapshot {
                    estop: true,
                    ..sample(2, lo - 0.2)
                },
            ),
            Fault::Board(bits) => h.sensor(
                t,
                &SensorSnapshot {
                    board_faults: bits,
                    ..sample(2, lo - 0.2)
                },
            ),
            _ => {
                h.check_timeout(1.0);
            }
        }
        assert_eq!(h.fault(), Some(fault), "case {i}");
        let d = h.decide();
        assert!(
            !d.driver && !d.valve && d.command == Command::SAFE,
            "case {i}: {d:?}"
        );
    }
    // Cleared only once the joint is back inside, then activated again.
    assert!(g.clear_fault(DT).unwrap_err().contains("past its range"));
    g.sensor(2.0 * DT, &sample(2, lo + 0.1));
    g.clear_fault(2.0 * DT).unwrap();
    g.activate(2.0 * DT).unwrap();
    assert!(g.is_active());
}

#[test]
fn rate_limits_ramp_commands_but_never_the_safe_value() {
    let safety = SafetyConfig {
        pressure_rate_limit: 1.0, // 0.004 MPa per period
        motor_rate_limit: 2500.0, // 10 N m per period
        ..SafetyConfig::default()
    };
    let mut g = active(safety, arb());
    let mut applied = Vec::new();
    for k in 1..=4 {
        g.offer_pressure(0.5, k as f64 * DT).unwrap();
        g.offer_motor(25.0, k as f64 * DT).unwrap();
        g.sensor(k as f64 * DT, &sample(k, 0.0));
        let d = g.decide();
        applied.push((d.command.pressure, d.command.motor_torque));
    }
    let expect = [(0.004, 10.0), (0.008, 20.0), (0.012, 25.0), (0.016, 25.0)];
    for ((p, m), (ep, em)) in applied.iter().zip(expect) {
        assert!(
            (p - ep).abs() < 1e-12 && (m - em).abs() < 1e-12,
            "{applied:?}"
        );
    }
    // Zero torque and a stale (vented) PAM come at once.
    g.offer_motor(0.0, 5.0 * DT).unwrap();
    g.sensor(5.0 * DT, &sample(5, 0.0));
    let d = g.decide();
    assert_eq!(d.command.motor_torque, 0.0);
    g.sensor(9.0 * DT, &sample(9, 0.0));
    let d = g.decide();
    assert_eq!(d.command, Command::SAFE);
}

#[test]
fn faults_latch_and_clear_only_on_request_once_the_cause_is_gone() {
    type Spoil = fn(&mut SensorSnapshot);
    let rows: [(&str, Spoil, Fault); 4] = [
        ("estop", |s| s.estop = true, Fault::EStop),
        ("velocity", |s| s.theta_dot = 21.0, Fault::OverVelocity),
        ("board", |s| s.board_faults = 0x4, Fault::Board(0x4)),
        ("reboot", |s| s.rebooted = true, Fault::BoardRebooted),
    ];
    for (name, spoil, fault) in rows {
        let mut g = active(no_rate(), arb());
        let mut bad = sample(1, 0.0);
        spoil(&mut bad);
        g.offer_pressure(0.3, DT).unwrap();
        g.offer_motor(5.0, DT).unwrap();
        g.sensor(DT, &bad);
        let d = g.decide();
        assert_eq!(d.status.mode, Mode::Latched(fault), "{name}");
        assert_eq!(
            (d.command, d.valve, d.driver),
            (Command::SAFE, false, false),
            "{name}"
        );
        assert!(!g.is_active(), "{name}");
        // Still latched on a good sample, and activation is refused.
        g.sensor(2.0 * DT, &sample(2, 0.0));
        assert_eq!(g.decide().status.mode, Mode::Latched(fault), "{name}");
        assert!(
            g.activate(2.0 * DT).unwrap_err().contains("clear_fault"),
            "{name}"
        );
        g.clear_fault(2.0 * DT).unwrap();
        assert_eq!(g.decide().status.mode, Mode::Inactive, "{name}");
        g.activate(2.0 * DT).unwrap();
        g.offer_pressure(0.3, 3.0 * DT).unwrap();
        g.offer_motor(5.0, 3.0 * DT).unwrap();
        g.sensor(3.0 * DT, &sample(3, 0.0));
        assert_eq!(g.decide().status.mode, Mode::Running, "{name}");
    }
}

#[test]
fn a_fault_whose_cause_persists_cannot_be_cleared() {
    let mut g = active(no_rate(), arb());
    let pressed = SensorSnapshot {
        estop: true,
        ..sample(1, 0.0)
    };
    g.sensor(DT, &pressed);
    let e = g.clear_fault(DT).unwrap_err();
    assert!(e.contains("e-stop"), "{e}");
    assert_eq!(g.fault(), Some(Fault::EStop));
}

#[test]
fn sensor_timeout_latches_only_when_active() {
    let mut g = Guard::new(SafetyConfig::default(), arb());
    g.sensor(0.0, &sample(0, 0.0));
    assert!(!g.check_timeout(1.0), "inactive: no fault");
    assert!(g.activate(1.0).unwrap_err().contains("no sensor data"));
    g.sensor(1.0, &sample(1, 0.0));
    g.activate(1.0).unwrap();
    assert!(!g.check_timeout(1.04));
    assert!(g.check_timeout(1.051));
    assert_eq!(g.fault(), Some(Fault::SensorTimeout));
    assert!(g.clear_fault(1.06).unwrap_err().contains("no sensor data"));
    g.sensor(1.07, &sample(2, 0.0));
    g.clear_fault(1.07).unwrap();
}

#[test]
fn inactive_guard_applies_nothing_and_board_faults_do_not_latch() {
    let mut g = Guard::new(no_rate(), arb());
    g.offer_pressure(0.3, 0.0).unwrap();
    g.offer_motor(5.0, 0.0).unwrap();
    g.sensor(
        0.0,
        &SensorSnapshot {
            board_faults: 1,
            ..sample(0, 0.0)
        },
    );
    let d = g.decide();
    assert_eq!(d.status.mode, Mode::Inactive);
    assert_eq!(d.command, Command::SAFE);
    assert!(g.fault().is_none());
    assert!(g.activate(0.0).unwrap_err().contains("board"));
    // Offers made before activation are not applied after it.
    g.sensor(DT, &sample(1, 0.0));
    g.activate(DT).unwrap();
    assert_eq!(g.decide().status.mode, Mode::Awaiting);
}

#[test]
fn lockstep_answered_means_both_commands_answer_this_sample() {
    let mut g = active(no_rate(), arb());
    g.sensor(DT, &sample(1, 0.0));
    assert!(!g.answered());
    g.offer_pressure(0.1, DT).unwrap();
    assert!(!g.answered());
    g.offer_motor(0.0, 0.0).unwrap();
    assert!(!g.answered(), "the motor answers the previous sample");
    g.offer_motor(0.0, DT).unwrap();
    assert!(g.answered());
}

/// Found by `safety_guard_properties`: each a sequence that once gave an unsafe output.
#[test]
fn a_non_finite_velocity_keeps_its_fault_latched() {
    let mut g = active(no_rate(), arb());
    let nan = SensorSnapshot {
        theta_dot: f64::NAN,
        ..sample(1, 0.0)
    };
    g.sensor(DT, &nan);
    assert_eq!(g.fault(), Some(Fault::OverVelocity));
    let e = g.clear_fault(DT).unwrap_err();
    assert!(e.contains("NaN"), "{e}");
    assert_eq!(g.fault(), Some(Fault::OverVelocity));
}

#[test]
fn both_limit_switches_at_once_give_no_torque() {
    let mut g = active(no_rate(), arb());
    let both = SensorSnapshot {
        limit_low: true,
        limit_high: true,
        ..sample(1, 0.0)
    };
    for torque in [-40.0, 40.0] {
        g.offer_pressure(0.3, DT).unwrap();
        g.offer_motor(torque, DT).unwrap();
        g.sensor(DT, &both);
        let d = g.decide();
        assert_eq!((d.command.motor_torque, d.command.pressure), (0.0, 0.0));
    }
}

#[test]
fn a_torque_ramped_at_an_end_of_the_range_never_pushes_out() {
    let safety = SafetyConfig {
        motor_rate_limit: 2500.0, // 10 N m per period
        ..no_rate()
    };
    let mut g = active(safety, arb());
    // -50 N m applied (falling at once is not rate limited), then the low switch closes
    // while the command swings to +30: the ramp starts from zero, not from -50.
    g.offer_motor(-50.0, 0.0).unwrap();
    g.offer_pressure(0.0, 0.0).unwrap();
    g.decide();
    let at_low = SensorSnapshot {
        limit_low: true,
        ..sample(1, 0.0)
    };
    g.sensor(DT, &at_low);
    g.offer_motor(30.0, DT).unwrap();
    g.offer_pressure(0.0, DT).unwrap();
    let d = g.decide();
    assert_eq!(d.command.motor_torque, 10.0);
    // And a command still pushing down gives none.
    g.offer_motor(-30.0, DT).unwrap();
    assert_eq!(g.decide().command.motor_torque, 0.0);
}

#[test]
fn damping_is_rate_limited_and_respects_the_limit_switches() {
    let safety = SafetyConfig {
        motor_rate_limit: 2500.0, // 10 N m per period
        ..no_rate()
    };
    let mut g = active(safety, arb());
    // Far below the range, falling: a range fault, damped by pushing up, 10 N m a period.
    let below = SensorSnapshot {
        theta_dot: -2.0,
        ..sample(1, safety.angle_min - 0.5)
    };
    g.sensor(DT, &below);
    assert_eq!(g.fault(), Some(Fault::JointRange));
    let ramp: Vec<f64> = (0..3).map(|_| g.decide().command.motor_torque).collect();
    assert_eq!(ramp, [10.0, 20.0, 30.0]);
    // The high switch reads closed as well: contradictory, so no torque.
    let contradictory = SensorSnapshot {
        limit_high: true,
        ..below
    };
    g.sensor(2.0 * DT, &contradictory);
    assert_eq!(g.decide().command.motor_torque, 0.0);
}

#[test]
fn activation_does_not_restart_the_sensor_timeout() {
    // sensor_timeout 50 ms: a sample 40 ms old still allows activation, but the timeout
    // runs from the sample, not from the activation.
    let mut g = Guard::new(SafetyConfig::default(), arb());
    g.sensor(1.0, &sample(0, 0.0));
    g.activate(1.04).unwrap();
    assert!(g.check_timeout(1.051));
    assert_eq!(g.fault(), Some(Fault::SensorTimeout));
}
