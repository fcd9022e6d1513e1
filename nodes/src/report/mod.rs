//! A plan's outputs: `trajectory.csv`, `summary.json`, `plot.png` and `plot.svg`.

pub mod bag_series;
pub mod csv;
pub mod execution_score;
pub mod identify_bag;
pub mod identify_plot;
pub mod plot;
pub mod summary;

use pe_hybrid::plan::Plan;
use pe_hybrid::task::Actuators;
use std::path::{Path, PathBuf};

/// Writing an output failed.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot draw {path}: {message}")]
    Plot { path: PathBuf, message: String },
}

/// Makes `dir` (and its parents) and checks a file can be written in it.
pub fn prepare_dir(dir: &Path) -> Result<(), ReportError> {
    let io = |source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(io)?;
    let probe = dir.join(".pe_plan_write_test");
    std::fs::write(&probe, b"").map_err(io)?;
    std::fs::remove_file(&probe).map_err(io)?;
    Ok(())
}

/// Writes every output of `plan` into `dir`; returns the paths written.
pub fn write_all(
    dir: &Path,
    plan: &Plan,
    preset: &str,
    actuators: Actuators,
) -> Result<Vec<PathBuf>, ReportError> {
    let csv_path = dir.join("trajectory.csv");
    csv::write(&csv_path, plan)?;
    let json_path = dir.join("summary.json");
    summary::write(&json_path, plan, preset, actuators)?;
    let series = plot::Series::from_plan(plan, preset);
    let png = dir.join("plot.png");
    let svg = dir.join("plot.svg");
    plot::draw(&png, &series)?;
    plot::draw(&svg, &series)?;
    Ok(vec![csv_path, json_path, png, svg])
}
