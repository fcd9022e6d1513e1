//! The paper's trends (MODEL.md section 11) reproduced by the planner with the shipped presets.

use pe_hybrid::ilqg::Problem;
use pe_hybrid::ilqg::Solver;
use pe_hybrid::model::ModelParams;
use pe_hybrid::preset::{Overrides, Preset};
use pe_hybrid::task::HybridProblem;

struct Outcome {
    rms: f64,
    pam_share: f64,
    final_state: [f64; 3],
}

fn run(preset: &str, frequency: Option<f64>) -> Outcome {
    let model = ModelParams::default();
    let p = Preset::builtin(preset).unwrap();
    let spec = p
        .to_spec(&Overrides {
            frequency,
            ..Default::default()
        })
        .unwrap();
    let problem = HybridProblem::new(&model, &spec);
    let mut s = Solver::new(p.solver, &problem, &problem.initial_controls()).unwrap();
    let sol = s.solve(&problem, |_| {});
    assert!(
        sol.stop.converged(),
        "{preset} {frequency:?}: {:?}",
        sol.stop
    );
    let n = problem.horizon();
    let (mut e2, mut pam, mut motor) = (0.0, 0.0, 0.0);
    for k in 0..n {
        let (r, _) = problem.cost().reference(k);
        e2 += (sol.states[k][0] - r).powi(2);
        pam += problem
            .dynamics()
            .delivered_pam_torque(&sol.states[k], &sol.controls[k]);
        motor += sol.controls[k][1].abs();
    }
    let x = sol.states[n];
    Outcome {
        rms: (e2 / n as f64).sqrt(),
        pam_share: pam / (pam + motor),
        final_state: [x[0], x[1], x[2]],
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
