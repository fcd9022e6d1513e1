//! The figure of a run, like the paper's Fig. 3 and Fig. 6: the angle against its reference,
//! the PAM torque and the motor torque over time (and, for a recorded run, commanded against
//! measured pressure), to PNG or SVG by the file's extension.

use super::ReportError;
use pe_hybrid::phases::{Phase, PhaseSpan};
use pe_hybrid::plan::Plan;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The time series one figure shows; every vector has the length of `t`.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub title: String,
    /// Time [s].
    pub t: Vec<f64>,
    /// Joint angle [rad].
    pub theta: Vec<f64>,
    /// Reference angle [rad].
    pub theta_ref: Vec<f64>,
    /// Delivered PAM torque [N m].
    pub pam_torque: Vec<f64>,
    /// The planner's PAM torque state tau_p [N m] (empty if not known).
    pub pam_state: Vec<f64>,
    /// Motor torque [N m].
    pub motor_torque: Vec<f64>,
    /// Commanded and measured pressure [MPa] (empty: no pressure panel).
    pub pressure_command: Vec<f64>,
    pub pressure_measured: Vec<f64>,
    /// The lead-ins and controlled ends, shaded: `(from, to, phase)` [s].
    pub phases: Vec<(f64, f64, Phase)>,
}

/// Phase spans as the panels shade them.
pub(crate) type Spans<'a> = &'a [(f64, f64, Phase)];

/// The shade of a phase (the task itself is not shaded).
fn shade(phase: Phase) -> RGBColor {
    match phase {
        Phase::LeadIn => RGBColor(200, 225, 245),
        _ => RGBColor(250, 225, 195),
    }
}

/// The shaded spans of a plan of N steps starting at `start` [s].
pub fn phase_spans(start: f64, dt: f64, n: usize, span: &PhaseSpan) -> Vec<(f64, f64, Phase)> {
    let at = |k: usize| start + k as f64 * dt;
    let mut v = vec![];
    if span.tracking_start > 0 {
        v.push((at(0), at(span.tracking_start), Phase::LeadIn));
    }
    if span.tracking_end < n {
        v.push((at(span.tracking_end), at(n), Phase::End));
    }
    v
}

impl Series {
    /// The series of a plan.
    pub fn from_plan(plan: &Plan, preset: &str) -> Self {
        let n = plan.solution.controls.len();
        let m = &plan.metrics;
        let title = match plan.spec.kind {
            pe_hybrid::task::TaskKind::Swing { frequency, .. } => format!(
                "swing {frequency} Hz, preset {preset}: RMS error {:.4} rad, PAM share {:.2}",
                m.rms_error, m.pam_share
            ),
            pe_hybrid::task::TaskKind::SwingUp { target_angle, .. } => format!(
                "swing-up to {:.1} deg, preset {preset}: final error {:.4} rad, {:.3} rad/s",
                target_angle.to_degrees(),
                m.final_angle_error,
                m.final_velocity_error
            ),
            pe_hybrid::task::TaskKind::Stop { .. } => {
                format!("controlled end, preset {preset}: brought to rest")
            }
        };
        Self {
            title,
            t: (0..n).map(|k| k as f64 * plan.dt).collect(),
            theta: plan.solution.states[..n].iter().map(|x| x[0]).collect(),
            theta_ref: plan.reference[..n].iter().map(|r| r.0).collect(),
            pam_torque: plan.delivered_pam.clone(),
            pam_state: plan.solution.states[..n].iter().map(|x| x[2]).collect(),
            motor_torque: plan.solution.controls.iter().map(|u| u[1]).collect(),
            pressure_command: vec![],
            pressure_measured: vec![],
            phases: phase_spans(0.0, plan.dt, n, &plan.span),
        }
    }
}

fn range(series: &[&[f64]]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &v in s.iter().filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

/// The runs of consecutive finite points of `ys` against `t`.
fn finite_runs(t: &[f64], ys: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = vec![];
    let mut current = vec![];
    for (&x, &y) in t.iter().zip(ys) {
        if x.is_finite() && y.is_finite() {
            current.push((x, y));
        } else if !current.is_empty() {
            runs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        runs.push(current);
    }
    runs
}

pub(crate) type Line<'a> = (&'a str, &'a [f64], RGBColor, bool);

pub(crate) fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    t: &[f64],
    y_label: &str,
    lines: &[Line],
    spans: Spans,
) -> Result<(), String> {
    let t_max = t.last().copied().unwrap_or(1.0).max(1e-9);
    let (lo, hi) = range(&lines.iter().map(|l| l.1).collect::<Vec<_>>());
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(y_label)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| e.to_string())?;
    // Lead-ins and ends behind the lines, named once in the legend.
    let mut named = [false; 2];
    for &(a, b, phase) in spans {
        let drawn = chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a, lo), (b, hi)],
                shade(phase).filled(),
            )))
            .map_err(|e| e.to_string())?;
        let i = usize::from(phase != Phase::LeadIn);
        if !named[i] {
            named[i] = true;
            let c = shade(phase);
            drawn
                .label(if i == 0 { "lead-in" } else { "controlled end" })
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], c.filled()));
        }
    }
    for &(name, ys, color, dashed) in lines {
        if ys.is_empty() {
            continue;
        }
        // Gaps (NaN: no plan, no command yet) break the line instead of drawing through.
        for (i, run) in finite_runs(t, ys).into_iter().enumerate() {
            let style = color.stroke_width(if dashed { 1 } else { 2 });
            let drawn = if dashed {
                chart.draw_series(DashedLineSeries::new(run, 6, 4, style))
            } else {
                chart.draw_series(LineSeries::new(run, style))
            }
            .map_err(|e| e.to_string())?;
            if i == 0 {
                drawn.label(name).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            }
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn draw_on<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, s: &Series) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(&s.title, ("sans-serif", 20))
        .map_err(|e| e.to_string())?;
    let with_pressure = !s.pressure_command.is_empty() || !s.pressure_measured.is_empty();
    let panels = root.split_evenly((if with_pressure { 4 } else { 3 }, 1));
    let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect::<Vec<_>>();
    let (theta, theta_ref) = (deg(&s.theta), deg(&s.theta_ref));
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(230, 120, 20);
    let green = RGBColor(44, 160, 44);
    let red = RGBColor(214, 39, 40);
    panel(
        &panels[0],
        &s.t,
        "angle [deg]",
        // The reference on top: it stays visible where the tracking is close.
        &[
            ("angle", &theta, blue, false),
            ("reference", &theta_ref, BLACK, true),
        ],
        &s.phases,
    )?;
    panel(
        &panels[1],
        &s.t,
        "PAM torque [N m]",
        &[
            ("delivered", &s.pam_torque, orange, false),
            (
                "valve state tau_p",
                &s.pam_state,
                RGBColor(150, 150, 150),
                true,
            ),
        ],
        &s.phases,
    )?;
    panel(
        &panels[2],
        &s.t,
        "motor torque [N m]",
        &[("motor", &s.motor_torque, green, false)],
        &s.phases,
    )?;
    if with_pressure {
        panel(
            &panels[3],
            &s.t,
            "pressure [MPa]",
            &[
                ("commanded", &s.pressure_command, red, true),
                ("measured", &s.pressure_measured, blue, false),
            ],
            &s.phases,
        )?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draws `series` into `path`: SVG if it ends in `.svg`, PNG otherwise.
pub fn draw(path: &Path, series: &Series) -> Result<(), ReportError> {
    let height = if series.pressure_command.is_empty() {
        900
    } else {
        1160
    };
    let result = if path.extension().is_some_and(|e| e == "svg") {
        draw_on(
            SVGBackend::new(path, (1200, height)).into_drawing_area(),
            series,
        )
    } else {
        draw_on(
            BitMapBackend::new(path, (1200, height)).into_drawing_area(),
            series,
        )
    };
    result.map_err(|message| ReportError::Plot {
        path: path.to_path_buf(),
        message,
    })
}
