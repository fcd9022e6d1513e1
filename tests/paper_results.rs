//! The paper's trends (docs/model.md §11) reproduced by the planner with the shipped presets.

use pe_hybrid::model::ModelParams;
use pe_hybrid::plan::plan;
use pe_hybrid::preset::{Overrides, Preset};

struct Outcome {
    rms: f64,
    pam_share: f64,
    final_state: [f64; 3],
}

fn run(preset: &str, frequency: Option<f64>) -> Outcome {
    let p = Preset::builtin(preset).unwrap();
    let spec = p
        .to_spec(&Overrides {
            frequency,
            ..Default::default()
        })
        .unwrap();
    let plan = plan(&ModelParams::default(), &spec, &p.solver, |_| {}).unwrap();
    let m = plan.metrics;
    assert!(m.stop.converged(), "{preset} {frequency:?}: {:?}", m.stop);
    // The metrics are recomputed here from the trajectory, independently of `plan`'s.
    let n = plan.solution.controls.len();
    let e2: f64 = (0..n)
        .map(|k| (plan.solution.states[k][0] - plan.reference[k].0).powi(2))
        .sum();
    assert!(((e2 / n as f64).sqrt() - m.rms_error).abs() < 1e-12);
    Outcome {
        rms: m.rms_error,
        pam_share: m.pam_share,
        final_state: m.final_state,
    }
}

#[test]
fn paper_deg_tracks_at_all_frequencies_and_the_pam_share_falls_with_frequency() {
    let shares: Vec<f64> = [0.5, 2.0, 4.0]
        .iter()
        .map(|&f| {
            let o = run("paper-deg", Some(f));
            assert!(o.rms < 0.03, "{f} Hz: RMS error {} rad", o.rms);
            o.pam_share
        })
        .collect();
    assert!(
        shares[0] > 0.95,
        "0.5 Hz: the PAM should give most of the torque: {}",
        shares[0]
    );
    assert!(shares[1] > 0.25 && shares[1] < 0.6, "2 Hz: {}", shares[1]);
    assert!(
        shares[2] < 0.25,
        "4 Hz: the motor should give most of the torque: {}",
        shares[2]
    );
    assert!(shares[0] > shares[1] && shares[1] > shares[2], "{shares:?}");
}

#[test]
fn paper_rad_gives_up_tracking_at_2_and_4_hz() {
    for f in [2.0, 4.0] {
        let o = run("paper-rad", Some(f));
        assert!(o.rms > 0.1, "{f} Hz: {}", o.rms);
    }
}

#[test]
fn swing_up_ends_at_the_top_at_rest() {
    let o = run("paper-swing-up", None);
    let [theta, theta_dot, _] = o.final_state;
    assert!(
        (theta - std::f64::consts::PI).abs() < 0.06,
        "final angle {theta}"
    );
    assert!(theta_dot.abs() < 0.2, "final velocity {theta_dot}");
    assert!(o.pam_share > 0.1, "the PAM is not used: {}", o.pam_share);
}
