//! Identification of an arm that is not the model from recorded runs (docs/identification.md):
//! the excitation experiment run on a simulated arm whose true parameters differ
//! from `params/model.yaml` (I +20 %, mu x2, mass +10 %, C +25 %, a PAM 15 % weaker than
//! its fits, 5 mm of laxity and a finite tendon stiffness, where the nominal model has
//! neither), with sensor noise and the I/O board's quantization; then the fits.

use pe_hybrid::identify::excite::{Excitation, ExciteSettings};
use pe_hybrid::identify::{identify, validate, IdentifyError, IdentifySettings, Record};
use pe_hybrid::model::ModelParams;
use pe_hybrid::plant::sim::NoiseConfig;
use pe_hybrid::plant::{SimConfig, SimPlant};

#[path = "common/arms.rs"]
mod arms;
use arms::{excitation_run, true_arm};

#[test]
fn identifies_an_arm_that_is_not_the_model() {
    let nominal = ModelParams::default();
    let truth = true_arm();
    let run = excitation_run(&truth, &nominal, 11);
    let id = identify(&run, &nominal, &IdentifySettings::default()).expect("identified");
    let est = |key: &str| {
        id.estimates
            .iter()
            .find(|e| e.key == key)
            .unwrap_or_else(|| panic!("no estimate of {key}: {:#?}", id.estimates))
    };
    let report: String = id
        .estimates
        .iter()
        .map(|e| {
            format!(
                "{} = {:.6} [{:.6}, {:.6}]\n",
                e.key, e.value, e.ci95[0], e.ci95[1]
            )
        })
        .chain(
            id.pam
                .notes
                .iter()
                .chain(&id.arm.notes)
                .map(|n| format!("{n}\n")),
        )
        .collect();
    println!("{report}");
    let within = |key: &str, truth: f64, rel: f64| {
        let e = est(key);
        assert!(
            (e.value - truth).abs() <= rel * truth.abs(),
            "{key}: {} against the true {truth} (allowed {} %)\n{report}",
            e.value,
            rel * 100.0
        );
        assert!(
            e.ci95[0] <= truth && truth <= e.ci95[1],
            "{key}: the true {truth} is outside the 95 % interval {:?}\n{report}",
            e.ci95
        );
    };
    within("arm.inertia", truth.arm.inertia, 0.03);
    within("arm.mgl", truth.mgl(), 0.03);
    within("arm.friction", truth.arm.friction, 0.15);
    within("pam.force_scale", 0.85, 0.05);
    within("valve.time_constant", truth.valve.time_constant, 0.05);
    within("pam.tendon_stiffness", 4.0e5, 0.20);
    let lax = est("pam.laxity");
    assert!(
        (lax.value - 0.005).abs() <= 0.001,
        "laxity {}\n{report}",
        lax.value
    );
    assert!(
        lax.ci95[0] <= 0.005 && 0.005 <= lax.ci95[1],
        "{:?}\n{report}",
        lax.ci95
    );
    // The true arm has no Coulomb friction.
    let c = &id.arm.coulomb;
    assert!(
        c.ci95[0] <= 0.0 && 0.0 <= c.ci95[1],
        "Coulomb friction {c:?}"
    );

    // Validation on a second run: the identified model predicts it better than the nominal.
    let second = excitation_run(&truth, &nominal, 12);
    let v_id = validate(&id.model, &second, 1.0).unwrap();
    let v_nom = validate(&nominal, &second, 1.0).unwrap();
    println!(
        "validation, 1 s windows: identified RMS {:.4} rad (max {:.4}), nominal RMS {:.4} rad (max {:.4})",
        v_id.angle_rms, v_id.angle_max, v_nom.angle_rms, v_nom.angle_max
    );
    assert!(
        v_id.angle_rms < 0.5 * v_nom.angle_rms,
        "{v_id:?} vs {v_nom:?}"
    );
    assert!(v_id.force_rms < 0.5 * v_nom.force_rms);
}

#[test]
fn an_arm_that_never_moved_is_refused_naming_what_is_missing() {
    let nominal = ModelParams::default();
    let n = 5000;
    let r = Record {
        dt: nominal.dt,
        theta: vec![0.8; n],
        pressure: (0..n).map(|k| 0.2 + 0.2 * ((k / 500) % 2) as f64).collect(),
        pressure_command: (0..n).map(|k| 0.2 + 0.2 * ((k / 500) % 2) as f64).collect(),
        force: vec![800.0; n],
        pam_torque: vec![20.0; n],
        motor_torque: vec![-8.0; n],
        segments: vec![],
    };
    match identify(&r, &nominal, &IdentifySettings::default()) {
        Err(IdentifyError::RankDeficient { parameters, .. }) => {
            assert!(!parameters.is_empty(), "no parameter named");
        }
        other => panic!("expected a rank-deficient fit, got {other:?}"),
    }
}

#[test]
fn a_motor_torque_of_the_wrong_sign_is_a_poor_fit() {
    let nominal = ModelParams::default();
    let mut run = excitation_run(&true_arm(), &nominal, 13);
    for u in &mut run.motor_torque {
        *u = -*u;
    }
    let err = identify(&run, &nominal, &IdentifySettings::default()).unwrap_err();
    assert!(matches!(err, IdentifyError::PoorFit { .. }), "{err:?}");
    assert!(err.to_string().contains("motor torque"), "{err}");
}

#[test]
fn torques_of_the_wrong_sign_give_a_negative_inertia_named() {
    let nominal = ModelParams::default();
    let mut run = excitation_run(&true_arm(), &nominal, 13);
    for (u, p) in run.motor_torque.iter_mut().zip(&mut run.pam_torque) {
        *u = -*u;
        *p = -*p;
    }
    let err = identify(&run, &nominal, &IdentifySettings::default()).unwrap_err();
    assert!(matches!(err, IdentifyError::NonPhysical { .. }), "{err:?}");
    assert!(err.to_string().contains("arm.inertia"), "{err}");
}

#[test]
fn a_record_with_a_hole_is_refused_naming_the_column() {
    let nominal = ModelParams::default();
    let mut run = excitation_run(&true_arm(), &nominal, 14);
    run.force[100] = f64::NAN;
    let err = identify(&run, &nominal, &IdentifySettings::default()).unwrap_err();
    assert!(
        err.to_string().contains("force") && err.to_string().contains("100"),
        "{err}"
    );
}

/// The `excite` task as the suite executes it: the plan from the hanging arm, followed by
/// the PAM converter and the motor stabilizer (the nominal model's controllers) on the true
/// arm; the run identifies the arm as well.
#[test]
fn the_excite_plan_run_by_the_controllers_from_the_hanging_arm_identifies_the_arm() {
    use pe_hybrid::control::closed_loop;
    use pe_hybrid::control::{MotorSettings, PamPiGains, PlannedTrajectory};
    use pe_hybrid::identify::excite_plan::excite_plan;
    use pe_hybrid::State;
    let nominal = ModelParams::default();
    let truth = true_arm();
    let settings = ExciteSettings {
        duration: 40.0,
        ..Default::default()
    };
    let e = Excitation::new(&settings, &nominal).unwrap();
    let plan = excite_plan(&e, &nominal, &State::new(0.0, 0.0, 0.0), 30.0);
    assert!(plan.lead_in >= 2.0 && (plan.reference[0].0).abs() < 1e-12);
    let trajectory = PlannedTrajectory {
        span: plan.span,
        gentle_motor_limit: plan.gentle_motor_limit,
        ..PlannedTrajectory::task_only(
            1,
            0.0,
            plan.dt,
            plan.states.clone(),
            plan.controls.clone(),
            plan.gains.clone(),
        )
    };
    let config = SimConfig {
        noise: NoiseConfig {
            pressure_std: 0.002,
            force_std: 2.0,
            velocity_std: 0.01,
            seed: 31,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut plant = SimPlant::new(&truth, &config);
    let n = plan.states.len();
    // The plan, and 2 s after it.
    let run = closed_loop::run(
        &mut plant,
        &nominal,
        &trajectory,
        PamPiGains::default(),
        MotorSettings::default(),
        n + 500,
    )
    .unwrap();
    // Within the experiment's limits, and the lead-in gentle.
    let lead = plan.span.tracking_start;
    let peak_lead = run[..lead]
        .iter()
        .map(|s| s.motor_torque.abs())
        .fold(0.0, f64::max);
    println!("the lead-in's motor peak: {peak_lead:.2} N m");
    assert!(
        peak_lead <= 30.0,
        "the lead-in's motor peak {peak_lead} N m"
    );
    // The end lowers the arm within the gentle limit and leaves it at rest, hanging: after
    // the plan, with both actuators off, it does not swing.
    let end = plan.span.tracking_end;
    let peak_end = run[end..n]
        .iter()
        .map(|s| s.motor_torque.abs())
        .fold(0.0, f64::max);
    println!("the end's motor peak: {peak_end:.2} N m");
    assert!(peak_end <= 30.0, "the end's motor peak {peak_end} N m");
    let after = &run[n..];
    assert!(after.iter().all(|s| s.motor_torque == 0.0));
    let swing = after.iter().map(|s| s.theta.abs()).fold(0.0, f64::max);
    let rate = after.iter().map(|s| s.theta_dot.abs()).fold(0.0, f64::max);
    println!("after the plan: |theta| <= {swing:.4} rad, |theta_dot| <= {rate:.4} rad/s");
    assert!(
        swing < 0.03 && rate < 0.1,
        "a free swing after the plan: {swing} rad, {rate} rad/s"
    );
    let worst = run[..n]
        .iter()
        .zip(&plan.reference)
        .map(|(s, r)| (s.theta - r.0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.3, "the arm left its set point by {worst} rad");
    let mut record = Record {
        dt: plan.dt,
        ..Default::default()
    };
    for s in &run[lead..end] {
        record.theta.push(s.measured.theta);
        record.pressure.push(s.measured.pressure);
        record.pressure_command.push(s.pressure_command);
        record.force.push(s.measured.force);
        record.pam_torque.push(s.measured.pam_torque);
        record.motor_torque.push(s.motor_torque);
    }
    let id = identify(&record, &nominal, &IdentifySettings::default()).expect("identified");
    let get = |k: &str| id.estimates.iter().find(|e| e.key == k).unwrap().value;
    let report: Vec<String> = id
        .estimates
        .iter()
        .map(|e| format!("{} = {:.5}", e.key, e.value))
        .collect();
    println!("{report:?}");
    // Every interval holds the true value.
    for (key, t) in [
        ("arm.inertia", truth.arm.inertia),
        ("arm.mgl", truth.mgl()),
        ("arm.friction", truth.arm.friction),
        ("pam.force_scale", 0.85),
        ("valve.time_constant", truth.valve.time_constant),
        ("pam.laxity", 0.005),
        ("pam.tendon_stiffness", 4.0e5),
    ] {
        let e = id.estimates.iter().find(|e| e.key == key).unwrap();
        assert!(
            e.ci95[0] <= t && t <= e.ci95[1],
            "{key}: the true {t} is outside {:?}",
            e.ci95
        );
    }
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(
        rel(get("arm.inertia"), truth.arm.inertia) <= 0.03,
        "{report:?}"
    );
    assert!(rel(get("arm.mgl"), truth.mgl()) <= 0.03, "{report:?}");
    assert!(
        rel(get("arm.friction"), truth.arm.friction) <= 0.15,
        "{report:?}"
    );
    assert!(rel(get("pam.force_scale"), 0.85) <= 0.05, "{report:?}");
    assert!(
        rel(get("valve.time_constant"), truth.valve.time_constant) <= 0.05,
        "{report:?}"
    );
    assert!((get("pam.laxity") - 0.005).abs() <= 0.001, "{report:?}");
    assert!(rel(get("pam.tendon_stiffness"), 4.0e5) <= 0.2, "{report:?}");
}

/// Runs joined end to end, with a jump of state at the join (the first cut mid-swing, the
/// second starting elsewhere): each is fitted on its own, and the result is as good.
#[test]
fn runs_joined_with_a_jump_between_them_identify_the_arm() {
    let nominal = ModelParams::default();
    let truth = true_arm();
    let a = excitation_run(&truth, &nominal, 51);
    let b = excitation_run(&truth, &nominal, 52);
    let joined = Record::concat(&[a.slice(0, 7000), b.slice(4321, b.len())]).unwrap();
    assert_eq!(joined.spans(), vec![(0, 7000), (7000, joined.len())]);
    let jump = (joined.theta[7000] - joined.theta[6999]).abs()
        + (joined.pressure[7000] - joined.pressure[6999]).abs();
    assert!(jump > 0.05, "the join has no jump ({jump})");
    let id = identify(&joined, &nominal, &IdentifySettings::default()).unwrap();
    // What a join can spoil: the filtered derivatives (the arm) and the valve's simulated
    // response. The PAM map's rows stand each on their own.
    let scale = id
        .estimates
        .iter()
        .find(|e| e.key == "pam.force_scale")
        .unwrap();
    println!(
        "two runs joined: force scale {:.4} ({:.4} .. {:.4})",
        scale.value, scale.ci95[0], scale.ci95[1]
    );
    assert!((scale.value / 0.85 - 1.0).abs() <= 0.05, "{scale:?}");
    assert!(scale.ci95[0] <= 0.85 && 0.85 <= scale.ci95[1], "{scale:?}");
    for (key, t, rel) in [
        ("arm.inertia", truth.arm.inertia, 0.03),
        ("arm.mgl", truth.mgl(), 0.03),
        ("arm.friction", truth.arm.friction, 0.15),
        ("valve.time_constant", truth.valve.time_constant, 0.05),
    ] {
        let e = id.estimates.iter().find(|e| e.key == key).unwrap();
        assert!(
            (e.value / t - 1.0).abs() <= rel && e.ci95[0] <= t && t <= e.ci95[1],
            "{key}: {} {:?} against the true {t}",
            e.value,
            e.ci95
        );
    }
}
