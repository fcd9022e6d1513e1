//! The 250 Hz step allocates nothing, from a sensor packet to a command packet: the board's
//! datagram decoded and calibrated (`BoardFrontEnd`), the safety layer (`Guard`), both
//! controllers' own step following a plan (`ControllerStep` of `PamLaw` and of `MotorLaw`, as
//! the nodes and the closed loop run them), the command datagram encoded. Counted with an allocator, as `no_alloc_in_iterations.rs` does for the solver.

use pe_hybrid::control::laws::{MotorLaw, PamLaw};
use pe_hybrid::control::{ControllerStep, MotorSettings, PamPiGains, Sample};
use pe_hybrid::hardware::frontend::BoardFrontEnd;
use pe_hybrid::hardware::{Calibration, CommandPacket, SensorPacket};
use pe_hybrid::model::ModelParams;
use pe_hybrid::plan::plan;
use pe_hybrid::plant::{Command, Plant, SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::safety::guard::Arbitration;
use pe_hybrid::safety::{Guard, SafetyConfig};
#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

#[test]
fn a_control_step_from_sensor_packet_to_command_packet_allocates_nothing() {
    let model = ModelParams::default();
    let p = Preset::builtin("paper-deg").unwrap();
    let spec = p
        .to_spec(&Overrides {
            frequency: Some(2.0),
            ..Default::default()
        })
        .unwrap();
    let solved = plan(&model, &spec, &p.solver, |_| {}).unwrap();
    let traj = solved.executable(1, 0.0);
    let cal = Calibration::default();
    let x0 = solved.solution.states[0];
    let mut arm = SimPlant::new(
        &model,
        &SimConfig {
            initial_angle: x0[0],
            ..Default::default()
        },
    );
    let mut front = BoardFrontEnd::new(&cal, &model, 40.0);
    let mut guard = Guard::new(
        SafetyConfig::default(),
        Arbitration {
            period: model.dt,
            command_timeout_periods: 3,
            safe_together: true,
            pressure_range: (0.0, 0.6),
            motor_range: 300.0,
            inertia: 0.75,
            mgl: 16.4808,
        },
    );
    let mut pam = ControllerStep::new(PamLaw::new(&model, PamPiGains::default()));
    let mut motor = ControllerStep::new(MotorLaw::new(&model, MotorSettings::default()).unwrap());
    pam.receive(traj.clone());
    motor.receive(traj);
    let mut applied = Command::SAFE;
    let mut step = |k: u32, guard: &mut Guard| {
        let m = arm.read().unwrap();
        let bytes = SensorPacket {
            sequence: k,
            board_time_us: u64::from(k) * 4000,
            encoder_count: cal.count_from_angle(m.theta),
            load_cell_adc: cal.adc_from_force(m.force),
            pressure_adc: cal.adc_from_pressure(m.pressure),
            supply_pressure_adc: cal.adc_from_supply_pressure(0.8),
            inputs: 0,
            status: 0,
            faults: 0,
        }
        .encode();
        let s = front.accept(&bytes).unwrap();
        let now = s.snapshot.time;
        guard.sensor(now, &s.snapshot);
        if k == 0 {
            guard.activate(now).unwrap();
        }
        let ms = &s.measurement;
        let sample = Sample {
            t: ms.time,
            theta: ms.theta,
            theta_dot: ms.theta_dot,
            pam_torque: Some(ms.pam_torque),
        };
        let pressure = pam.step(&sample).0.pressure;
        let torque = motor.step(&sample).0.output.torque;
        guard.offer_pressure(pressure, now).unwrap();
        guard.offer_motor(torque, now).unwrap();
        assert!(guard.answered());
        let d = guard.decide();
        let out = CommandPacket::decode(&front.command(&d)).unwrap();
        applied = Command {
            pressure: cal.pressure_from_dac(out.regulator_dac),
            motor_torque: cal.torque_from_dac(out.motor_dac),
        };
        arm.write(&applied).unwrap();
        arm.advance(model.dt).unwrap();
    };
    // Warm up (the first step may set things up), then count.
    for k in 0..10 {
        step(k, &mut guard);
    }
    let before = allocations();
    for k in 10..1000 {
        step(k, &mut guard);
    }
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "{} allocations in 990 steps",
        after - before
    );
    assert!(
        guard.is_active(),
        "the guard stayed active: {:?}",
        guard.fault()
    );
    assert!(applied.pressure > 0.0, "the PAM was driven");
}
