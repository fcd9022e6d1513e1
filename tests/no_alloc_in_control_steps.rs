//! The 250 Hz step allocates nothing, from a sensor packet to a command packet: the board's
//! datagram decoded and calibrated (`BoardFrontEnd`), the safety layer (`Guard`), both
//! controllers following a plan (`PamController`, `MotorController`), the command datagram
//! encoded. Counted with an allocator, as `no_alloc_in_iterations.rs` does for the solver.

use pe_hybrid::control::PlannedTrajectory;
use pe_hybrid::control::{MotorController, MotorSettings, PamController, PamPiGains};
use pe_hybrid::hardware::frontend::BoardFrontEnd;
use pe_hybrid::hardware::{Calibration, CommandPacket, SensorPacket};
use pe_hybrid::model::{HybridDynamics, ModelParams};
use pe_hybrid::plan::plan;
use pe_hybrid::plant::{Command, Plant, SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::safety::guard::Arbitration;
use pe_hybrid::safety::{Guard, SafetyConfig};
use pe_hybrid::State;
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
    let dynamics = HybridDynamics::new(&model);
    let mut pam = PamController::new(&model, PamPiGains::default());
    let mut motor = MotorController::new(&model, MotorSettings::default()).unwrap();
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
        let st = traj.step_at(ms.time);
        let pressure = match &st {
            Some(st) => {
                let demand = PlannedTrajectory::pam_demand(st, dynamics.beta());
                pam.next(&demand, ms.theta, ms.pam_torque, model.dt)
                    .pressure
            }
            None => pam.safe().pressure,
        };
        let torque = motor
            .next(
                &State::new(ms.theta, ms.theta_dot, ms.pam_torque),
                st.as_ref(),
            )
            .torque;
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
