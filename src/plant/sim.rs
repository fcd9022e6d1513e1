//! The simulated arm: the forward PAM model (pressure following its command with time
//! constant C, force from eq. 2 at alpha*, torque r F limited as in eq. 11), the motor with
//! its limit, gravity and friction.
//!
//! The wire is the only path from the muscle to the joint, so its tension is the delivered
//! torque over the pulley radius: eq. 2's force capped where eq. 11 caps the torque, and 0
//! (slack) at or beyond theta_max. The load cell reads that tension, as a load cell in a
//! real wire does; it can never read more than the joint receives (docs/model.md §5).
//!
//! Integration: classical Runge-Kutta 4 on `(theta, theta_dot, pressure)` with the commands
//! held over the sample (zero-order hold, as the real regulator and current driver see
//! them), over `substeps` sub-steps per call. RK4 because the dynamics are smooth between
//! the few kinks of the torque limit, so 1 ms sub-steps leave an error far below sensor
//! noise (the test checks convergence against a much finer step), while semi-implicit Euler
//! at the same cost would drift in energy over a 10 s swing.

use super::noise::Gaussian;
use super::{Command, Measurement, Plant, PlantError};
use crate::model::{ModelParams, PamMap, TorqueLimits};
use serde::{Deserialize, Serialize};

/// Sensor noise standard deviations (0 = noiseless) and the generator's seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Encoder [rad].
    pub angle_std: f64,
    /// Velocity estimate [rad/s].
    pub velocity_std: f64,
    /// Pressure sensor [MPa].
    pub pressure_std: f64,
    /// Load cell [N].
    pub force_std: f64,
    pub seed: u64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            angle_std: 0.0,
            velocity_std: 0.0,
            pressure_std: 0.0,
            force_std: 0.0,
            seed: 1,
        }
    }
}

/// A torque pushed on the joint from outside (a person, a bump): `torque` over plant time
/// `[start, start + duration)`, held over each sample. The default pushes nothing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TorquePulse {
    /// [s] on the plant clock.
    pub start: f64,
    /// [s]; 0 = no pulse.
    pub duration: f64,
    /// [N m], positive toward larger angles.
    pub torque: f64,
}

impl TorquePulse {
    /// The external torque over the sample starting at `t`.
    pub fn torque_at(&self, t: f64) -> f64 {
        if self.duration > 0.0 && t >= self.start && t < self.start + self.duration {
            self.torque
        } else {
            0.0
        }
    }
}

/// Simulation settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// RK4 sub-steps per `advance` of one sample. Default 4 (1 ms at 250 Hz).
    pub substeps: usize,
    /// Motor torque limit [N m]. Default 300.
    pub motor_limit: f64,
    /// Initial angle [rad].
    pub initial_angle: f64,
    /// Initial velocity [rad/s].
    pub initial_velocity: f64,
    /// Initial PAM pressure [MPa].
    pub initial_pressure: f64,
    pub noise: NoiseConfig,
    /// A push from outside (tests of recovery).
    pub pulse: TorquePulse,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substeps: 4,
            motor_limit: 300.0,
            initial_angle: 0.0,
            initial_velocity: 0.0,
            initial_pressure: 0.0,
            noise: NoiseConfig::default(),
            pulse: TorquePulse::default(),
        }
    }
}

/// The simulated PE hybrid arm.
#[derive(Debug, Clone)]
pub struct SimPlant {
    model: ModelParams,
    config: SimConfig,
    pam: PamMap,
    limits: TorqueLimits,
    time: f64,
    theta: f64,
    theta_dot: f64,
    pressure: f64,
    command: Command,
    locked: Option<f64>,
    noise: Gaussian,
    /// The external torque of the current sample [N m].
    external: f64,
}

impl SimPlant {
    /// A plant at the configured initial state; `model` is assumed validated.
    pub fn new(model: &ModelParams, config: &SimConfig) -> Self {
        Self {
            model: *model,
            config: *config,
            pam: PamMap::new(&model.pam),
            limits: TorqueLimits::new(&model.limits),
            time: 0.0,
            theta: config.initial_angle,
            theta_dot: config.initial_velocity,
            pressure: config.initial_pressure,
            command: Command {
                pressure: config.initial_pressure,
                motor_torque: 0.0,
            },
            locked: None,
            noise: Gaussian::new(config.noise.seed),
            external: 0.0,
        }
    }

    /// Holds the joint at `theta` (a calibration rig), or frees it with `None`.
    pub fn lock_joint(&mut self, theta: Option<f64>) {
        self.locked = theta;
        if let Some(t) = theta {
            self.theta = t;
            self.theta_dot = 0.0;
        }
    }

    /// Sets the true state.
    pub fn set_state(&mut self, theta: f64, theta_dot: f64, pressure: f64) {
        self.theta = theta;
        self.theta_dot = theta_dot;
        self.pressure = pressure;
    }

    /// The true (noise-free) `(theta, theta_dot, pressure)`.
    pub fn true_state(&self) -> (f64, f64, f64) {
        (self.theta, self.theta_dot, self.pressure)
    }

    /// The delivered PAM torque at a pressure and angle: eq. 2's force on the pulley,
    /// limited as eq. 11 says.
    fn pam_torque_at(&self, pressure: f64, theta: f64) -> f64 {
        let f = self.pam.force_at(pressure, theta).value;
        self.limits
            .saturate(self.pam.params().pulley_radius * f, theta)
            .value
    }

    /// The PAM torque delivered to the joint now [N m] (true, noise-free).
    pub fn pam_torque(&self) -> f64 {
        self.pam_torque_at(self.pressure, self.theta)
    }

    /// The wire's tension now [N] (true, noise-free): the delivered torque over the pulley
    /// radius. What a load cell in the wire reads.
    pub fn wire_force(&self) -> f64 {
        self.pam_torque() / self.pam.params().pulley_radius
    }

    /// The command in force, as applied: the pressure clamped to the regulator's range,
    /// the motor torque to `motor_limit`.
    pub fn applied(&self) -> Command {
        self.command
    }

    fn derivative(&self, s: [f64; 3]) -> [f64; 3] {
        let [theta, theta_dot, pressure] = s;
        let p_dot = (self.command.pressure - pressure) / self.model.valve.time_constant;
        if self.locked.is_some() {
            return [0.0, 0.0, p_dot];
        }
        let tau_pam = self.pam_torque_at(pressure, theta);
        let a = &self.model.arm;
        let accel = (tau_pam + self.command.motor_torque + self.external - a.friction * theta_dot
            + self.model.gravity_sign() * self.model.mgl() * theta.sin())
            / a.inertia;
        [theta_dot, accel, p_dot]
    }

    fn rk4(&self, s: [f64; 3], h: f64) -> [f64; 3] {
        let add =
            |a: [f64; 3], b: [f64; 3], c: f64| [a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2]];
        let k1 = self.derivative(s);
        let k2 = self.derivative(add(s, k1, h / 2.0));
        let k3 = self.derivative(add(s, k2, h / 2.0));
        let k4 = self.derivative(add(s, k3, h));
        [0, 1, 2].map(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }
}

impl Plant for SimPlant {
    fn read(&mut self) -> Result<Measurement, PlantError> {
        let n = self.config.noise;
        let force = self.wire_force();
        let mut noisy = |std: f64| {
            if std > 0.0 {
                std * self.noise.sample()
            } else {
                0.0
            }
        };
        let force_meas = (force + noisy(n.force_std)).max(0.0);
        let theta_meas = self.theta + noisy(n.angle_std);
        let theta_dot_meas = self.theta_dot + noisy(n.velocity_std);
        let pressure_meas = self.pressure + noisy(n.pressure_std);
        let r = self.pam.params().pulley_radius;
        Ok(Measurement {
            time: self.time,
            theta: theta_meas,
            theta_dot: theta_dot_meas,
            pressure: pressure_meas,
            pressure_command: self.command.pressure,
            force: force_meas,
            // From the load cell, as the hardware bridge computes it.
            pam_torque: r * force_meas,
            motor_torque: self.command.motor_torque,
            contraction: self.pam.contraction(self.theta),
        })
    }

    fn write(&mut self, command: &Command) -> Result<(), PlantError> {
        if !command.pressure.is_finite() {
            return Err(PlantError::NonFiniteCommand {
                field: "pressure",
                value: command.pressure,
            });
        }
        if !command.motor_torque.is_finite() {
            return Err(PlantError::NonFiniteCommand {
                field: "motor_torque",
                value: command.motor_torque,
            });
        }
        let p = &self.model.pam;
        self.command = Command {
            pressure: command.pressure.clamp(p.regulator_min, p.regulator_max),
            motor_torque: command
                .motor_torque
                .clamp(-self.config.motor_limit, self.config.motor_limit),
        };
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<(), PlantError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(PlantError::BadTimeStep(dt));
        }
        let n = self.config.substeps.max(1);
        let h = dt / n as f64;
        self.external = self.config.pulse.torque_at(self.time);
        let mut s = [self.theta, self.theta_dot, self.pressure];
        for _ in 0..n {
            s = self.rk4(s, h);
        }
        if let Some(t) = self.locked {
            s[0] = t;
            s[1] = 0.0;
        }
        [self.theta, self.theta_dot, self.pressure] = s;
        self.time += dt;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn elastic_model() -> ModelParams {
        let mut m = ModelParams::default();
        m.pam.tendon_stiffness = Some(4.0e5);
        m.pam.laxity = -0.002;
        m
    }

    /// The inverse map's pressure for a PAM torque reproduces that torque within 1% once the
    /// pressure has settled, over the whole valid range.
    #[test]
    fn inverse_pressure_reproduces_torque_after_settling() {
        for model in [ModelParams::default(), elastic_model()] {
            let pam = PamMap::new(&model.pam);
            let limits = TorqueLimits::new(&model.limits);
            let mut checked = 0;
            for i in 0..12 {
                let theta = 1.5 * i as f64 / 11.0;
                let top = limits
                    .tau_max(theta)
                    .min(pam.torque_at(model.pam.regulator_max, theta).value);
                for j in 1..=10 {
                    let tau = top * j as f64 / 10.0;
                    let p = pam.pressure_for_torque(tau, theta);
                    if p.flags.any() {
                        continue; // outside the valid range (e.g. below the zero-force pressure)
                    }
                    let mut plant = SimPlant::new(&model, &SimConfig::default());
                    plant.lock_joint(Some(theta));
                    plant
                        .write(&Command {
                            pressure: p.value,
                            motor_torque: 0.0,
                        })
                        .unwrap();
                    for _ in 0..1250 {
                        plant.advance(model.dt).unwrap(); // 5 s = 12.5 time constants
                    }
                    let m = plant.read().unwrap();
                    assert!(
                        (m.pam_torque - tau).abs() <= 0.01 * tau,
                        "theta {theta} tau {tau}: got {}",
                        m.pam_torque
                    );
                    checked += 1;
                }
            }
            assert!(
                checked > 100,
                "only {checked} points inside the valid range"
            );
        }
    }

    /// The load cell reads the tension that moves the arm: r F is the delivered torque
    /// (never more than eq. 11 allows, 0 beyond theta_max), at every pressure and angle,
    /// with a rigid wire and with laxity and a tendon spring.
    #[test]
    fn the_load_cell_reads_the_torque_the_joint_receives() {
        for model in [ModelParams::default(), elastic_model()] {
            let limits = TorqueLimits::new(&model.limits);
            let r = model.pam.pulley_radius;
            let mut capped = 0;
            for i in 0..=40 {
                let theta = -0.5 + 2.5 * i as f64 / 40.0;
                for j in 0..=12 {
                    let pressure = model.pam.regulator_max * j as f64 / 12.0;
                    let mut plant = SimPlant::new(&model, &SimConfig::default());
                    plant.set_state(theta, 0.0, pressure);
                    let m = plant.read().unwrap();
                    let delivered = plant.pam_torque();
                    assert!((r * m.force - delivered).abs() < 1e-9, "{theta} {pressure}");
                    assert!((m.pam_torque - delivered).abs() < 1e-9);
                    let limit = if theta >= model.limits.theta_max {
                        0.0
                    } else {
                        limits.tau_max(theta)
                    };
                    assert!(m.pam_torque <= limit + 1e-9, "{theta} {pressure}: {m:?}");
                    let map = PamMap::new(&model.pam).torque_at(pressure, theta).value;
                    if map > limit + 1e-6 {
                        capped += 1;
                    }
                }
            }
            assert!(capped > 50, "only {capped} points beyond the limit");
        }
    }

    /// What the load cell reads is what accelerates the arm: a locked-then-released arm's
    /// first acceleration equals (r F + motor - friction - gravity) / I from the readings.
    #[test]
    fn the_measured_torques_explain_the_acceleration() {
        let model = ModelParams::default();
        for (theta, pressure) in [(0.8, 0.45), (0.3, 0.1), (1.2, 0.6), (1.7, 0.5)] {
            let mut plant = SimPlant::new(&model, &SimConfig::default());
            plant.set_state(theta, 0.0, pressure);
            plant
                .write(&Command {
                    pressure,
                    motor_torque: -5.0,
                })
                .unwrap();
            let m = plant.read().unwrap();
            let dt = 1e-5;
            plant.advance(dt).unwrap();
            let accel = plant.true_state().1 / dt;
            let expected = (m.total_torque() - model.mgl() * theta.sin()) / model.arm.inertia;
            assert!(
                (accel - expected).abs() < 1e-3 * expected.abs().max(1.0),
                "at {theta} rad, {pressure} MPa: {accel} against {expected}"
            );
        }
    }

    #[test]
    fn rk4_substeps_converge() {
        let model = ModelParams::default();
        let run = |substeps| {
            let cfg = SimConfig {
                substeps,
                initial_angle: 1.2,
                ..Default::default()
            };
            let mut p = SimPlant::new(&model, &cfg);
            p.write(&Command {
                pressure: 0.0,
                motor_torque: 1.0,
            })
            .unwrap();
            for _ in 0..500 {
                p.advance(model.dt).unwrap();
            }
            p.true_state()
        };
        let (a, b) = (run(4), run(64));
        assert!(
            (a.0 - b.0).abs() < 1e-5 && (a.1 - b.1).abs() < 1e-4,
            "{a:?} {b:?}"
        );
    }

    #[test]
    fn free_fall_conserves_energy_without_friction() {
        let mut model = ModelParams::default();
        model.arm.friction = 0.0;
        let cfg = SimConfig {
            initial_angle: std::f64::consts::FRAC_PI_2,
            ..Default::default()
        };
        let mut p = SimPlant::new(&model, &cfg);
        let energy = |p: &SimPlant| {
            let (t, w, _) = p.true_state();
            0.5 * model.arm.inertia * w * w - model.mgl() * t.cos()
        };
        let e0 = energy(&p);
        for _ in 0..2500 {
            p.advance(model.dt).unwrap();
        }
        assert!(
            (energy(&p) - e0).abs() < 1e-6 * model.mgl(),
            "{} {}",
            energy(&p),
            e0
        );
    }

    #[test]
    fn bad_commands_are_rejected_and_limits_applied() {
        let model = ModelParams::default();
        let mut p = SimPlant::new(
            &model,
            &SimConfig {
                motor_limit: 10.0,
                ..Default::default()
            },
        );
        assert!(p
            .write(&Command {
                pressure: f64::NAN,
                motor_torque: 0.0
            })
            .is_err());
        assert!(p.advance(-1.0).is_err());
        p.write(&Command {
            pressure: 5.0,
            motor_torque: 50.0,
        })
        .unwrap();
        let m = p.read().unwrap();
        assert_eq!((m.pressure_command, m.motor_torque), (0.6, 10.0));
    }

    #[test]
    fn noise_is_seeded() {
        let model = ModelParams::default();
        let cfg = SimConfig {
            noise: NoiseConfig {
                angle_std: 0.01,
                seed: 3,
                ..Default::default()
            },
            ..Default::default()
        };
        let (mut a, mut b) = (SimPlant::new(&model, &cfg), SimPlant::new(&model, &cfg));
        let (ma, mb) = (a.read().unwrap(), b.read().unwrap());
        assert_eq!(ma.theta, mb.theta);
        assert!(ma.theta != 0.0);
    }
}
