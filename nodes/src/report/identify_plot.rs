//! The identification's figure: on the validation record, the measured angle against the
//! identified and the nominal model simulated in windows, and the load cell's force against
//! the two PAM maps.

use super::plot::panel;
use super::ReportError;
use pe_hybrid::identify::{Record, Validation};
use pe_hybrid::model::{ModelParams, PamMap};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The longest span drawn [s] (the first seconds of the validation record).
const SPAN: f64 = 30.0;

/// What the figure shows.
pub struct IdentifyFigure<'a> {
    pub title: String,
    pub record: &'a Record,
    pub identified: &'a ModelParams,
    pub nominal: &'a ModelParams,
    pub v_identified: &'a Validation,
    pub v_nominal: &'a Validation,
}

fn draw_on<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    f: &IdentifyFigure,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let root = root
        .titled(&f.title, ("sans-serif", 20))
        .map_err(|e| e.to_string())?;
    let panels = root.split_evenly((2, 1));
    let r = f.record;
    let n = r.len().min((SPAN / r.dt) as usize);
    let t: Vec<f64> = (0..n).map(|k| k as f64 * r.dt).collect();
    let deg = |v: &[f64]| v[..n].iter().map(|x| x.to_degrees()).collect::<Vec<_>>();
    let measured = deg(&r.theta);
    let sim_id = deg(&f.v_identified.simulated_theta);
    let sim_nom = deg(&f.v_nominal.simulated_theta);
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(230, 120, 20);
    let grey = RGBColor(150, 150, 150);
    panel(
        &panels[0],
        &t,
        "angle [deg]",
        // The measurement on top: it stays visible where the identified model is close.
        &[
            ("nominal model", &sim_nom, grey, true),
            ("identified model, 1 s windows", &sim_id, orange, false),
            ("measured", &measured, blue, false),
        ],
        &[],
    )?;
    let force = |m: &ModelParams| {
        let map = PamMap::new(&m.pam);
        (0..n)
            .map(|k| map.force_at(r.pressure[k], r.theta[k]).value)
            .collect::<Vec<_>>()
    };
    let (f_id, f_nom) = (force(f.identified), force(f.nominal));
    panel(
        &panels[1],
        &t,
        "wire force [N]",
        &[
            ("nominal map", &f_nom, grey, true),
            ("identified map", &f_id, orange, false),
            ("load cell", &r.force[..n], blue, false),
        ],
        &[],
    )?;
    root.present().map_err(|e| e.to_string())
}

/// Draws the figure into `path`: SVG if it ends in `.svg`, PNG otherwise.
pub fn draw(path: &Path, figure: &IdentifyFigure) -> Result<(), ReportError> {
    let size = (1200, 800);
    let result = if path.extension().is_some_and(|e| e == "svg") {
        draw_on(SVGBackend::new(path, size).into_drawing_area(), figure)
    } else {
        draw_on(BitMapBackend::new(path, size).into_drawing_area(), figure)
    };
    result.map_err(|message| ReportError::Plot {
        path: path.to_path_buf(),
        message,
    })
}
