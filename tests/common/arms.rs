//! The arm that is not the model (params/arms/mismatched.yaml), its I/O board, and an
//! excitation run on it: shared by the identification and the mismatched-arm tests.
#![allow(dead_code)]

use pe_hybrid::identify::excite::{run_on, Excitation, ExciteSettings};
use pe_hybrid::identify::Record;
use pe_hybrid::model::ModelParams;
use pe_hybrid::plant::sim::NoiseConfig;
use pe_hybrid::plant::{Measurement, SimConfig, SimPlant};

/// The true arm: params/arms/mismatched.yaml.
pub fn true_arm() -> ModelParams {
    let m = ModelParams::from_yaml(include_str!("../../params/arms/mismatched.yaml")).unwrap();
    let n = ModelParams::default();
    assert!((m.arm.inertia / n.arm.inertia - 1.2).abs() < 1e-12);
    assert!((m.arm.friction / n.arm.friction - 2.0).abs() < 1e-12);
    assert!((m.arm.mass / n.arm.mass - 1.1).abs() < 1e-12);
    assert!((m.valve.time_constant / n.valve.time_constant - 1.25).abs() < 1e-12);
    assert_eq!(
        (m.pam.force_scale, m.pam.laxity, m.pam.tendon_stiffness),
        (0.85, 0.005, Some(4.0e5))
    );
    m
}

/// The board's resolution (params/hardware.yaml): encoder, load cell, pressure sensor.
const ANGLE_COUNT: f64 = std::f64::consts::TAU / 20000.0;
const FORCE_COUNT: f64 = 0.2;
const PRESSURE_COUNT: f64 = 1.7e-5;

fn quantize(x: f64, q: f64) -> f64 {
    (x / q).round() * q
}

/// The I/O board's reading of a measurement: encoder, load cell and pressure sensor
/// quantized; the PAM torque from the quantized force, as the bridge computes it (r F,
/// nothing else: the load cell is all the bridge has).
pub fn board(truth: &ModelParams) -> impl FnMut(Measurement) -> Measurement {
    let r = truth.pam.pulley_radius;
    move |mut m| {
        m.theta = quantize(m.theta, ANGLE_COUNT);
        m.force = quantize(m.force, FORCE_COUNT);
        m.pressure = quantize(m.pressure, PRESSURE_COUNT);
        m.pam_torque = r * m.force;
        m
    }
}

/// Runs the excitation on `truth` (noise seed `seed`) and records what the bridge would.
pub fn excitation_run(truth: &ModelParams, nominal: &ModelParams, seed: u64) -> Record {
    let settings = ExciteSettings {
        seed,
        ..Default::default()
    };
    let e = Excitation::new(&settings, nominal).unwrap();
    let config = SimConfig {
        initial_angle: settings.center,
        motor_limit: 300.0,
        noise: NoiseConfig {
            angle_std: 0.0,
            velocity_std: 0.01,
            pressure_std: 0.002,
            force_std: 2.0,
            seed,
        },
        ..Default::default()
    };
    let mut plant = SimPlant::new(truth, &config);
    let samples = run_on(&mut plant, &e, nominal.dt, board(truth)).unwrap();
    Record::from_samples(nominal.dt, &samples)
}
