//! Plans from an arm measured with its muscle empty (0 MPa, hanging at rest: the state a
//! plan starts from is then `model::measured_state`'s negative torque, docs/model.md §4).
//! The muscle has to fill before it pulls; the plan knows it, still uses the PAM as a plan
//! from a muscle just taut does, and the simulated arm, whose valve lags the pressure,
//! follows it.

use pe_hybrid::control::closed_loop;
use pe_hybrid::control::{MotorSettings, PamPiGains};
use pe_hybrid::model::{measured_state, ModelParams, State};
use pe_hybrid::phases::PhaseSettings;
use pe_hybrid::plan::plan;
use pe_hybrid::plant::{SimConfig, SimPlant};
use pe_hybrid::preset::{Overrides, Preset};

struct Executed {
    pam_share: f64,
    /// Closed loop, over the task's steps [rad].
    rms: f64,
    /// Closed loop, over the lead-in [rad].
    lead_in_max: f64,
}

fn swing_from(x0: State) -> Executed {
    let model = ModelParams::default();
    let p = Preset::builtin("paper-deg").unwrap();
    let spec = p
        .to_spec(&Overrides {
            frequency: Some(2.0),
            ..Default::default()
        })
        .unwrap()
        .executed_from(x0, PhaseSettings::default());
    let planned = plan(&model, &spec, &p.solver, |_| {}).unwrap();
    let n = planned.solution.controls.len();
    let mut plant = SimPlant::new(&model, &SimConfig::default());
    let run = closed_loop::run(
        &mut plant,
        &model,
        &planned.executable(1, 0.0),
        PamPiGains::default(),
        MotorSettings::default(),
        n,
    )
    .unwrap();
    let (ts, te) = (planned.span.tracking_start, planned.span.tracking_end);
    let err = |k: usize| run[k].theta - planned.reference[k].0;
    let rms = ((ts..te).map(|k| err(k).powi(2)).sum::<f64>() / (te - ts) as f64).sqrt();
    let lead_in_max = (0..ts).map(|k| err(k).abs()).fold(0.0, f64::max);
    eprintln!(
        "from tau_p = {:.2} N m: PAM share {:.3}, closed-loop RMS {rms:.4} rad, lead-in max {lead_in_max:.4} rad",
        x0[2], planned.metrics.pam_share
    );
    Executed {
        pam_share: planned.metrics.pam_share,
        rms,
        lead_in_max,
    }
}

#[test]
fn a_swing_from_an_empty_muscle_uses_the_pam_and_is_followed() {
    let model = ModelParams::default();
    let empty = measured_state(&model, 0.0, 0.0, 0.0, 0.0);
    assert!(empty[2] < -1.0, "an empty muscle's state: {empty}");
    let taut = swing_from(State::zeros());
    let filled = swing_from(empty);
    assert!(
        filled.pam_share > 0.2 && filled.pam_share > 0.8 * taut.pam_share,
        "PAM share {} from the empty muscle, {} from the taut one",
        filled.pam_share,
        taut.pam_share
    );
    assert!(filled.rms < 0.02, "closed-loop RMS {} rad", filled.rms);
    assert!(
        filled.lead_in_max <= taut.lead_in_max + 1e-3,
        "lead-in off by {} rad from the empty muscle, {} from the taut one",
        filled.lead_in_max,
        taut.lead_in_max
    );
}
