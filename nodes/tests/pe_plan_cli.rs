//! `pe_plan` end to end: its outputs, and its errors for bad arguments.

use std::path::Path;
use std::process::Command;

fn pe_plan(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pe_plan"))
        .args(args)
        .output()
        .expect("pe_plan runs")
}

#[test]
fn swing_writes_csv_summary_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = pe_plan(&[
        "swing",
        "--freq",
        "2",
        "--duration",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // One progress line per iteration on stderr.
    let stderr = String::from_utf8_lossy(&o.stderr);
    let iter_lines = stderr.lines().filter(|l| l.starts_with("iter")).count();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["iterations"].as_u64().unwrap() as usize, iter_lines);
    for key in [
        "task",
        "preset",
        "n_steps",
        "dt",
        "cost",
        "iterations",
        "solve_ms",
        "rms_error",
        "pam_share",
        "final_state",
    ] {
        assert!(!summary[key].is_null(), "summary.json lacks {key}");
    }
    assert_eq!(summary["task"], "swing");
    assert_eq!(summary["preset"], "paper-deg");
    assert_eq!(summary["n_steps"], 500);
    assert_eq!(summary["final_state"].as_array().unwrap().len(), 3);
    assert!(summary["rms_error"].as_f64().unwrap() < 0.03);

    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,theta,theta_dot,tau_p,u1,tau_m,theta_ref,theta_dot_ref"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 500);
    assert!(rows.iter().all(|r| r.len() == 8));
    assert_eq!(rows[0][0], 0.0);
    assert!((rows[1][0] - 0.004).abs() < 1e-12);
    // x_0 is the preset's initial state: on the reference, the PAM holding gravity.
    assert!((rows[0][1] - 0.644).abs() < 1e-12 && rows[0][2] == 0.0);
    assert!((rows[0][3] - 4.2 * 9.81 * 0.4 * 0.644f64.sin()).abs() < 1e-9);
    // tau_p follows the valve lag from u1: tau_p[k+1] = tau_p[k] + beta u1[k].
    let beta = 1.0 - (-0.004f64 / 0.4).exp();
    for w in rows.windows(2) {
        assert!((w[1][3] - (w[0][3] + beta * w[0][4])).abs() < 1e-9);
    }
    for f in ["plot.png", "plot.svg"] {
        let p = out.join(f);
        assert!(
            std::fs::metadata(&p).unwrap().len() > 10_000,
            "{f} is too small to hold a plot"
        );
    }
    let png = std::fs::read(out.join("plot.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(out.join("plot.svg")).unwrap();
    assert!(
        svg.contains("angle [deg]")
            && svg.contains("motor torque [N m]")
            && svg.contains("reference")
    );
}

#[test]
fn swing_up_reaches_the_top() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let o = pe_plan(&["swing-up", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        o.stderr.is_empty(),
        "--quiet printed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["task"], "swing_up");
    let x = s["final_state"].as_array().unwrap();
    assert!((x[0].as_f64().unwrap() - std::f64::consts::PI).abs() < 0.06);
    assert!(x[1].as_f64().unwrap().abs() < 0.2);
}

fn assert_one_line_error(args: &[&str], must_name: &str) {
    let o = pe_plan(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: exit {:?}", o.status);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "{args:?}: not one line:\n{stderr}"
    );
    assert!(
        stderr.contains(must_name),
        "{args:?}: {stderr} does not name {must_name}"
    );
    assert!(!stderr.contains("panicked"));
}

#[test]
fn bad_arguments_give_one_line_naming_the_argument() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let out = out.to_str().unwrap();
    assert_one_line_error(&["swing", "--freq", "-1", "--out", out], "--freq");
    assert_one_line_error(&["swing", "--freq", "NaN", "--out", out], "--freq");
    assert_one_line_error(&["swing", "--freq", "abc", "--out", out], "--freq");
    assert_one_line_error(&["swing", "--out", out], "--freq");
    assert_one_line_error(
        &["swing", "--freq", "2", "--duration", "0", "--out", out],
        "--duration",
    );
    assert_one_line_error(
        &["swing", "--freq", "2", "--preset", "nope", "--out", out],
        "nope",
    );
    assert_one_line_error(
        &["swing-up", "--preset", "paper-deg", "--out", out],
        "--preset",
    );
    // An unwritable output directory: a path below a regular file.
    let file = dir.path().join("file");
    std::fs::write(&file, b"").unwrap();
    let below = file.join("sub");
    assert_one_line_error(
        &["swing", "--freq", "2", "--out", below.to_str().unwrap()],
        "--out",
    );
    assert!(
        !Path::new(out).exists(),
        "a failed run created its output directory"
    );
}
