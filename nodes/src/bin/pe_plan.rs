//! `pe_plan`: the offline iLQG planner for the PE hybrid arm.
//!
//! ```text
//! pe_plan swing --freq F [--preset paper-deg] [--amplitude A] [--offset O] [--duration T] --out DIR
//! pe_plan swing-up [--preset paper-swing-up] [--target-angle RAD] [--duration T] --out DIR
//! pe_plan presets
//! ```
//! Writes `DIR/trajectory.csv`, `DIR/summary.json`, `DIR/plot.png` and `DIR/plot.svg`.

use clap::{Args, Parser, Subcommand};
use pe_hybrid::ilqg::IterationInfo;
use pe_hybrid::model::ModelParams;
use pe_hybrid::plan::plan;
use pe_hybrid::preset::{Overrides, Preset, TaskType};
use pe_hybrid::task::Actuators;
use pe_hybrid_nodes::report;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "pe_plan",
    version,
    about = "Offline iLQG planner for the pneumatic-electric hybrid arm"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Track offset + amplitude sin(2 pi f t) (the paper's Fig. 3).
    Swing(SwingArgs),
    /// Swing up from hanging to the target angle, ending at rest (the paper's Fig. 6).
    SwingUp(SwingUpArgs),
    /// List the built-in presets.
    Presets,
}

#[derive(Args)]
struct Common {
    /// A built-in preset (see `pe_plan presets`).
    #[arg(long)]
    preset: Option<String>,
    /// A preset YAML file instead of a built-in one.
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    preset_file: Option<PathBuf>,
    /// Model parameters (default: the built-in ones, equal to params/model.yaml).
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Which actuators the plan may use: both, pam-only or motor-only.
    #[arg(long, value_enum, default_value = "both")]
    actuators: ActuatorsArg,
    /// No per-iteration progress lines.
    #[arg(long)]
    quiet: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ActuatorsArg {
    Both,
    PamOnly,
    MotorOnly,
}

impl From<ActuatorsArg> for Actuators {
    fn from(a: ActuatorsArg) -> Self {
        match a {
            ActuatorsArg::Both => Actuators::Both,
            ActuatorsArg::PamOnly => Actuators::PamOnly,
            ActuatorsArg::MotorOnly => Actuators::MotorOnly,
        }
    }
}

#[derive(Args)]
struct SwingArgs {
    /// Reference frequency f [Hz].
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    freq: f64,
    /// Reference amplitude [rad] (default: the preset's).
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    amplitude: Option<f64>,
    /// Reference offset [rad] (default: the preset's).
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    offset: Option<f64>,
    /// Duration [s] (default: the preset's).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration: Option<f64>,
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct SwingUpArgs {
    /// Target angle [rad] (default: the preset's, pi).
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    target_angle: Option<f64>,
    /// Duration [s] (default: the preset's).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration: Option<f64>,
    #[command(flatten)]
    common: Common,
}

/// A failure with the one line that explains it and the exit code.
struct Failure {
    message: String,
    code: u8,
}

fn usage(message: impl Into<String>) -> Failure {
    Failure {
        message: message.into(),
        code: 2,
    }
}

fn runtime(message: impl Into<String>) -> Failure {
    Failure {
        message: message.into(),
        code: 1,
    }
}

/// The command-line flag of a validated field, so errors name what the user typed.
fn flag_of(key: &str) -> &'static str {
    match key {
        "frequency" => "--freq",
        "amplitude" => "--amplitude",
        "offset" => "--offset",
        "duration" => "--duration",
        "target_angle" => "--target-angle",
        _ => "--preset",
    }
}

fn load_preset(common: &Common, task: TaskType) -> Result<Preset, Failure> {
    let preset = if let Some(path) = &common.preset_file {
        let text = std::fs::read_to_string(path)
            .map_err(|e| usage(format!("--preset-file {}: {e}", path.display())))?;
        Preset::from_yaml(&text)
            .map_err(|e| usage(format!("--preset-file {}: {e}", path.display())))?
    } else if let Some(name) = &common.preset {
        Preset::builtin(name).map_err(|e| usage(format!("--preset: {e}")))?
    } else {
        Preset::default_for(task)
    };
    if preset.task != task {
        return Err(usage(format!(
            "--preset: `{}` is a {} preset, not a {} one",
            preset.name,
            preset.task.name(),
            task.name()
        )));
    }
    Ok(preset)
}

fn load_model(common: &Common) -> Result<ModelParams, Failure> {
    match &common.model {
        None => Ok(ModelParams::default()),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| usage(format!("--model {}: {e}", path.display())))?;
            ModelParams::from_yaml(&text)
                .map_err(|e| usage(format!("--model {}: {e}", path.display())))
        }
    }
}

fn progress_line(i: &IterationInfo) {
    let step = i.step.map_or("rejected".to_string(), |a| format!("{a:.4}"));
    eprintln!(
        "iter {:>4}  cost {:.6e}  lambda {:.2e}  step {step:>8}  reduction {:.3e}",
        i.iteration, i.cost, i.lambda, i.reduction
    );
}

fn run(cli: Cli) -> Result<(), Failure> {
    let (task, overrides, common) = match cli.command {
        Command::Presets => {
            for name in Preset::builtin_names() {
                let p = Preset::builtin(name).map_err(|e| runtime(e.to_string()))?;
                println!("{name:<16} {:<9} {}", p.task.name(), p.description);
            }
            return Ok(());
        }
        Command::Swing(a) => (
            TaskType::Swing,
            Overrides {
                frequency: Some(a.freq),
                amplitude: a.amplitude,
                offset: a.offset,
                duration: a.duration,
                target_angle: None,
            },
            a.common,
        ),
        Command::SwingUp(a) => (
            TaskType::SwingUp,
            Overrides {
                duration: a.duration,
                target_angle: a.target_angle,
                ..Default::default()
            },
            a.common,
        ),
    };
    let preset = load_preset(&common, task)?;
    let mut model = load_model(&common)?;
    let mut spec = preset.to_spec(&overrides).map_err(|e| {
        let key = match &e {
            pe_hybrid::model::ParamError::OutOfRange { key, .. } => key.clone(),
            _ => String::new(),
        };
        usage(format!("{}: {e}", flag_of(&key)))
    })?;
    let actuators = Actuators::from(common.actuators);
    actuators.restrict(&mut model, &mut spec);
    report::prepare_dir(&common.out).map_err(|e| usage(format!("--out: {e}")))?;

    let quiet = common.quiet;
    let result = plan(&model, &spec, &preset.solver, |i| {
        if !quiet {
            progress_line(i)
        }
    })
    .map_err(|e| runtime(format!("planner: {e}")))?;
    let written = report::write_all(&common.out, &result, &preset.name, actuators)
        .map_err(|e| runtime(e.to_string()))?;

    let m = &result.metrics;
    let what = match task {
        TaskType::Swing => format!("swing {} Hz", overrides.frequency.unwrap_or_default()),
        TaskType::SwingUp => "swing-up".to_string(),
    };
    println!(
        "{what} (preset {}, actuators {actuators:?}): cost {:.6e}, {} iterations, {:.1} ms, {} ({:?}); RMS error {:.4} rad; \
         PAM share {:.3}; final state [{:.4}, {:.4}, {:.3}]",
        preset.name,
        m.cost,
        m.iterations,
        m.solve_ms,
        if m.stop.converged() { "converged" } else { "NOT converged" },
        m.stop,
        m.rms_error,
        m.pam_share,
        m.final_state[0],
        m.final_state[1],
        m.final_state[2]
    );
    for path in written {
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = match pe_hybrid_nodes::cli::parse::<Cli>(std::env::args_os()) {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
