//! `pe_identify` on bags as the suite records them (the plant bridge's joint states, PAM
//! states and the motor stabilizer's commands), written here from a simulated excitation
//! run on an arm that is not the model (params/arms/mismatched.yaml), without DDS.

use pe_hybrid::identify::excite::{run_on, Excitation, ExciteSettings, Sample};
use pe_hybrid::model::ModelParams;
use pe_hybrid::plant::sim::NoiseConfig;
use pe_hybrid::plant::{SimConfig, SimPlant};
use pe_hybrid_msgs::*;
use pe_hybrid_nodes::bag::codec::{self, Kind};
use pe_hybrid_nodes::bag::{BagMessage, BagOptions, BagWriter, OfferedQos, TopicInfo};
use std::path::{Path, PathBuf};
use std::process::Command;

const T0: i64 = 1_000_000_000;

fn truth() -> ModelParams {
    ModelParams::from_yaml(include_str!("../../params/arms/mismatched.yaml")).unwrap()
}

fn run(seed: u64, still: bool) -> Vec<Sample> {
    let nominal = ModelParams::default();
    let settings = ExciteSettings {
        seed,
        duration: 40.0,
        ..Default::default()
    };
    let e = Excitation::new(&settings, &nominal).unwrap();
    let truth = truth();
    let config = SimConfig {
        initial_angle: settings.center,
        noise: NoiseConfig {
            pressure_std: 0.002,
            force_std: 2.0,
            seed,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut plant = SimPlant::new(&truth, &config);
    if still {
        plant.lock_joint(Some(settings.center));
    }
    run_on(&mut plant, &e, nominal.dt, |m| m).unwrap()
}

fn header(k: usize) -> Header {
    Header {
        stamp: Time::from_nanos(T0 + k as i64 * 4_000_000),
        frame_id: String::new(),
    }
}

/// A bag of the run as the suite records it; `with_pam: false` leaves out the PAM states.
fn write_bag(dir: &Path, samples: &[Sample], with_pam: bool) {
    let q = OfferedQos {
        reliable: true,
        transient_local: false,
        depth: 10,
    };
    let mut w = BagWriter::create(dir, BagOptions::default()).unwrap();
    let js = w
        .add_topic(
            TopicInfo::known(
                "/pe_arm/joint_states",
                &Kind::JointState.type_name(),
                vec![q],
            )
            .unwrap(),
        )
        .unwrap();
    let ps = w
        .add_topic(
            TopicInfo::known("/pe_arm/pam/state", &Kind::PamState.type_name(), vec![q]).unwrap(),
        )
        .unwrap();
    let mc = w
        .add_topic(
            TopicInfo::known(
                "/pe_arm/motor/torque_command",
                &Kind::MotorCommand.type_name(),
                vec![q],
            )
            .unwrap(),
        )
        .unwrap();
    for (k, s) in samples.iter().enumerate() {
        let m = &s.measured;
        let t = (T0 + k as i64 * 4_000_000) as u64;
        let put = |w: &mut BagWriter, topic, data: Vec<u8>| {
            w.write(&BagMessage {
                topic,
                log_time: t + 1000,
                publish_time: t,
                data,
            })
            .unwrap()
        };
        let state = JointState {
            header: header(k),
            name: vec!["knee".into()],
            position: vec![m.theta],
            velocity: vec![m.theta_dot],
            effort: vec![m.pam_torque + m.motor_torque],
        };
        put(&mut w, js, codec::encode(&state).unwrap());
        if with_pam {
            let p = PamState {
                header: header(k),
                pressure: m.pressure,
                pressure_command: m.pressure_command,
                force: m.force,
                torque: m.pam_torque,
                contraction: m.contraction,
            };
            put(&mut w, ps, codec::encode(&p).unwrap());
        }
        let c = MotorCommand {
            header: header(k),
            plan_id: 1,
            torque: s.command.motor_torque,
            feedforward: 0.0,
            feedback: 0.0,
            mode: 1,
            saturated: false,
        };
        put(&mut w, mc, codec::encode(&c).unwrap());
    }
    w.close().unwrap();
}

fn pe_identify(args: &[&Path]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pe_identify"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn identifies_the_mismatched_arm_from_two_bags_and_the_suite_can_load_it() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("excite1"), dir.path().join("excite2"));
    write_bag(&a, &run(21, false), true);
    write_bag(&b, &run(22, false), true);
    let out: PathBuf = dir.path().join("identified.yaml");
    let (ok, log) = pe_identify(&[&a, &b, Path::new("--out"), &out]);
    assert!(ok, "{log}");
    let text = std::fs::read_to_string(&out).unwrap();
    let m = ModelParams::from_yaml(&text).expect("the written model loads");
    let t = truth();
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    assert!(rel(m.arm.inertia, t.arm.inertia) <= 0.03, "{log}");
    assert!(rel(m.mgl(), t.mgl()) <= 0.03, "{log}");
    assert!(rel(m.arm.friction, t.arm.friction) <= 0.15, "{log}");
    assert!(rel(m.pam.force_scale, 0.85) <= 0.05, "{log}");
    assert!(
        rel(m.valve.time_constant, t.valve.time_constant) <= 0.05,
        "{log}"
    );
    assert!((m.pam.laxity - 0.005).abs() <= 0.001, "{log}");
    assert!(rel(m.pam.tendon_stiffness.unwrap(), 4.0e5) <= 0.2, "{log}");
    // The report and the figure are beside it, with every estimate and the validation.
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("identified.yaml.report.json")).unwrap(),
    )
    .unwrap();
    assert!(
        report["estimates"].as_array().unwrap().len() >= 7,
        "{report}"
    );
    let v = &report["validation"];
    assert!(
        v["identified"]["angle_rms_rad"].as_f64().unwrap()
            < 0.5 * v["nominal"]["angle_rms_rad"].as_f64().unwrap(),
        "{v}"
    );
    assert!(
        std::fs::metadata(dir.path().join("identified.yaml.png"))
            .unwrap()
            .len()
            > 10_000
    );
    assert!(log.contains("validation"), "{log}");
}

#[test]
fn a_bag_without_pam_states_is_refused_naming_the_topic_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("nopam");
    write_bag(&a, &run(23, false), false);
    let out = dir.path().join("m.yaml");
    let (ok, log) = pe_identify(&[&a, Path::new("--out"), &out]);
    assert!(!ok);
    assert!(
        log.contains("PamState") && log.contains("pam/state"),
        "{log}"
    );
    assert!(log.contains("no model written"), "{log}");
    assert!(!out.exists());
}

#[test]
fn an_arm_that_never_moved_is_too_little_excitation_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("still");
    write_bag(&a, &run(24, true), true);
    let out = dir.path().join("m.yaml");
    let (ok, log) = pe_identify(&[&a, Path::new("--out"), &out]);
    assert!(!ok);
    // The arm's fit fails: a joint that never moved says nothing of its inertia. (At one
    // angle the PAM map's scale and laxity are still told apart, by the fits' shape in
    // pressure, once the offset, which is one with them there, is left out.)
    assert!(
        log.contains("do not determine") && log.contains("arm.inertia"),
        "{log}"
    );
    assert!(!out.exists() && !dir.path().join("m.yaml.report.json").exists());
}

/// A load cell that reads twice the wire's force (a wrong N per count, or a force the wire
/// cannot carry): the equation of motion does not fit, and pe_identify says which signal
/// disagrees.
#[test]
fn a_load_cell_reading_twice_the_force_is_named_as_what_disagrees() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("double");
    let mut samples = run(25, false);
    for s in &mut samples {
        s.measured.force *= 2.0;
        s.measured.pam_torque *= 2.0;
    }
    write_bag(&a, &samples, true);
    let out = dir.path().join("m.yaml");
    let (ok, log) = pe_identify(&[&a, Path::new("--out"), &out]);
    assert!(!ok, "{log}");
    assert!(log.contains("equation of motion"), "{log}");
    assert!(
        log.contains("exceeds what the pressure can give") && log.contains("fits at 0.50 times"),
        "{log}"
    );
    assert!(!out.exists());
}
