//! `pe_identify`: the arm's model from recorded runs (docs/model.md §10).
//!
//! ```text
//! pe_identify BAG... --out FILE [--model FILE] [--validate BAG] [--report FILE] [--plot FILE]
//! ```
//! Reads the plant bridge's topics from each bag (joint states, PAM states, motor commands),
//! fits the PAM map, the arm and the valve, and writes `FILE`, a model in
//! `params/model.yaml`'s keys that every node loads (`model_file`, launch `model:=FILE`);
//! beside it `FILE.report.json` (each estimate with its 95 % interval, the residuals, the
//! validation) and `FILE.png` (the validation against the measurement). The validation
//! record is `--validate`, else the last of several bags, else the last quarter of one. On
//! any error nothing is written.

use clap::Parser;
use pe_hybrid::identify::{identify, validate, Identified, IdentifySettings, Record, Validation};
use pe_hybrid::model::ModelParams;
use pe_hybrid_nodes::bag::BagReader;
use pe_hybrid_nodes::report::identify_bag::record_from_bag;
use pe_hybrid_nodes::report::identify_plot::{self, IdentifyFigure};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "pe_identify",
    version,
    about = "Identify the PE hybrid arm's model from recorded runs (rosbag2: MCAP or sqlite3)"
)]
struct Cli {
    /// Bags (directories with metadata.yaml, or .mcap / .db3 files) of runs on the arm,
    /// e.g. `pe_request excite` recorded with record:=true.
    #[arg(required = true, value_name = "BAG")]
    bags: Vec<PathBuf>,
    /// The model file to write (params/model.yaml's keys).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// The model the runs were made with (default: the built-in one, = params/model.yaml).
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// A bag to validate on (default: the last of several bags, else the last quarter).
    #[arg(long, value_name = "BAG")]
    validate: Option<PathBuf>,
    /// The report (default: FILE.report.json).
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// The figure, .png or .svg (default: FILE.png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Use every row, not only those where a plan was being executed.
    #[arg(long)]
    all_rows: bool,
    /// The zero-phase low-pass before differentiating the angle [Hz].
    #[arg(long, default_value_t = IdentifySettings::default().cutoff_hz)]
    cutoff: f64,
}

fn read(path: &Path, all_rows: bool) -> Result<Record, String> {
    let mut bag = BagReader::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let r = record_from_bag(&mut bag, all_rows).map_err(|e| format!("{}: {e}", path.display()))?;
    for d in &bag.damage {
        eprintln!("pe_identify: warning: {d}");
    }
    eprintln!(
        "pe_identify: {}: {} joint states{}, {} rows used ({:.1} s in {} span(s))",
        path.display(),
        r.joint_states,
        if r.duplicates > 0 {
            format!(" ({} with a repeated stamp left out)", r.duplicates)
        } else {
            String::new()
        },
        r.record.len(),
        r.record.len() as f64 * r.record.dt,
        r.spans
    );
    Ok(r.record)
}

fn with_extension(path: &Path, ext: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(ext);
    PathBuf::from(s)
}

fn model_yaml(id: &Identified, bags: &[PathBuf]) -> Result<String, String> {
    let body = yaml_serde::to_string(&id.model).map_err(|e| e.to_string())?;
    let mut head = String::from(
        "# The PE hybrid arm model identified by pe_identify (docs/model.md §10), in\n\
         # params/model.yaml's keys. Load it into every node with model_file (launch model:=).\n",
    );
    head.push_str(&format!(
        "# From: {}\n",
        bags.iter()
            .map(|b| b.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    for e in &id.estimates {
        head.push_str(&format!(
            "#   {} = {:.6} (95 %: {:.6} .. {:.6}) {}\n",
            e.key, e.value, e.ci95[0], e.ci95[1], e.unit
        ));
    }
    Ok(head + &body)
}

fn summary(v: &Validation) -> serde_json::Value {
    serde_json::json!({
        "window_s": v.window,
        "windows": v.windows,
        "angle_rms_rad": v.angle_rms,
        "angle_max_rad": v.angle_max,
        "pressure_rms_mpa": v.pressure_rms,
        "force_rms_n": v.force_rms,
    })
}

fn run(cli: &Cli) -> Result<(), String> {
    let nominal = match &cli.model {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
            ModelParams::from_yaml(&text).map_err(|e| format!("{}: {e}", p.display()))?
        }
        None => ModelParams::default(),
    };
    let settings = IdentifySettings {
        cutoff_hz: cli.cutoff,
        ..Default::default()
    };
    settings
        .validate(nominal.dt)
        .map_err(|e| format!("--cutoff: {e}"))?;
    let mut records = cli
        .bags
        .iter()
        .map(|b| read(b, cli.all_rows))
        .collect::<Result<Vec<_>, _>>()?;
    let (fit, check, how) = if let Some(v) = &cli.validate {
        let r = read(v, cli.all_rows)?;
        (
            Record::concat(&records).map_err(|e| e.to_string())?,
            r,
            format!("{}", v.display()),
        )
    } else if records.len() > 1 {
        let last = records.pop().expect("several");
        (
            Record::concat(&records).map_err(|e| e.to_string())?,
            last,
            format!("{} (the last bag)", cli.bags[cli.bags.len() - 1].display()),
        )
    } else {
        let r = &records[0];
        let cut = r.len() * 3 / 4;
        (
            r.slice(0, cut),
            r.slice(cut, r.len()),
            "the last quarter of the bag".to_string(),
        )
    };
    if (fit.dt - nominal.dt).abs() > 1e-4 * nominal.dt {
        return Err(format!(
            "the bags' period {:.6} s is not the model's dt = {} s",
            fit.dt, nominal.dt
        ));
    }
    eprintln!(
        "pe_identify: fitting on {} rows ({:.1} s), validating on {how} ({} rows)",
        fit.len(),
        fit.len() as f64 * fit.dt,
        check.len()
    );
    let id = identify(&fit, &nominal, &settings).map_err(|e| e.to_string())?;
    for e in &id.estimates {
        eprintln!(
            "pe_identify: {:<22} {:>14.6} {:<22} (95 %: {:.6} .. {:.6}; nominal {:.6})",
            e.key, e.value, e.unit, e.ci95[0], e.ci95[1], e.nominal
        );
    }
    for n in id.pam.notes.iter().chain(&id.arm.notes) {
        eprintln!("pe_identify: note: {n}");
    }
    eprintln!(
        "pe_identify: latencies found: motor command {} period(s), valve command {} period(s); \
         Coulomb friction {:.3} N m (95 %: {:.3} .. {:.3}, not in the model)",
        id.arm.motor_delay,
        id.valve.delay,
        id.arm.coulomb.value,
        id.arm.coulomb.ci95[0],
        id.arm.coulomb.ci95[1]
    );
    let window = 1.0;
    let v_id = validate(&id.model, &check, window).map_err(|e| format!("validation: {e}"))?;
    let v_nom = validate(&nominal, &check, window).map_err(|e| format!("validation: {e}"))?;
    eprintln!(
        "pe_identify: validation ({} windows of {window} s): angle RMS {:.4} rad (nominal \
         model {:.4}), max {:.4} rad ({:.4}); force RMS {:.1} N ({:.1})",
        v_id.windows,
        v_id.angle_rms,
        v_nom.angle_rms,
        v_id.angle_max,
        v_nom.angle_max,
        v_id.force_rms,
        v_nom.force_rms
    );
    let report_path = cli
        .report
        .clone()
        .unwrap_or_else(|| with_extension(&cli.out, ".report.json"));
    let plot_path = cli
        .plot
        .clone()
        .unwrap_or_else(|| with_extension(&cli.out, ".png"));
    let report = serde_json::json!({
        "bags": cli.bags,
        "validation_record": how,
        "rows_fitted": fit.len(),
        "rows_validated": check.len(),
        "estimates": id.estimates,
        "pam": id.pam,
        "arm": id.arm,
        "valve": id.valve,
        "validation": { "identified": summary(&v_id), "nominal": summary(&v_nom) },
        "model_file": cli.out,
    });
    let yaml = model_yaml(&id, &cli.bags)?;
    // Everything is ready: write the figure and the report, the model last.
    let figure = IdentifyFigure {
        title: format!(
            "identified model on {how}: angle RMS {:.4} rad (nominal {:.4}) in 1 s windows",
            v_id.angle_rms, v_nom.angle_rms
        ),
        record: &check,
        identified: &id.model,
        nominal: &nominal,
        v_identified: &v_id,
        v_nominal: &v_nom,
    };
    // Each file is written beside its place and renamed there only once all three are.
    let tmp = |p: &Path| {
        let mut name = p.file_name().unwrap_or_default().to_owned();
        name.push(".partial");
        p.with_file_name(name)
    };
    // The figure's backend picks its format by the extension: keep it last.
    let plot_tmp = plot_path.with_file_name(format!(
        ".partial.{}",
        plot_path.file_name().unwrap_or_default().to_string_lossy()
    ));
    let (report_tmp, model_tmp) = (tmp(&report_path), tmp(&cli.out));
    let written = (|| -> Result<(), String> {
        identify_plot::draw(&plot_tmp, &figure).map_err(|e| e.to_string())?;
        std::fs::write(
            &report_tmp,
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?,
        )
        .map_err(|e| format!("{}: {e}", report_path.display()))?;
        std::fs::write(&model_tmp, yaml).map_err(|e| format!("{}: {e}", cli.out.display()))?;
        Ok(())
    })();
    if let Err(e) = written {
        for p in [&plot_tmp, &report_tmp, &model_tmp] {
            let _ = std::fs::remove_file(p);
        }
        return Err(e);
    }
    for (from, to) in [
        (&plot_tmp, &plot_path),
        (&report_tmp, &report_path),
        (&model_tmp, &cli.out),
    ] {
        std::fs::rename(from, to).map_err(|e| format!("{}: {e}", to.display()))?;
    }
    eprintln!(
        "pe_identify: wrote {} (the model), {} and {}",
        cli.out.display(),
        report_path.display(),
        plot_path.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = match pe_hybrid_nodes::cli::parse::<Cli>(std::env::args_os()) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pe_identify: error: {e}");
            eprintln!("pe_identify: no model written");
            ExitCode::FAILURE
        }
    }
}
