//! `pe_board_emulator`: the real arm's I/O board, emulated. It speaks the UDP protocol of
//! docs/hardware-protocol.md with the simulated arm behind the board's converters, so the
//! hardware bridge can be run and tested without the rig.
//!
//! ```text
//! pe_board_emulator [--bind 127.0.0.1:7300] [--peer ADDR] [--lockstep] [--log FILE] ...
//! ```
//! SIGUSR1 presses the e-stop input, SIGUSR2 releases it; SIGINT/SIGTERM stop cleanly
//! (the log is flushed). See `--help` for every flag.

use clap::{Parser, ValueEnum};
use pe_hybrid::hardware::Calibration;
use pe_hybrid::model::{ModelParams, ParamError};
use pe_hybrid::plant::SimConfig;
use pe_hybrid_nodes::emulator::{
    run, Board, BoardConfig, Controls, Link, LinkConfig, LossDirection, RunOptions,
};
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "pe_board_emulator",
    version,
    about = "Emulates the PE hybrid arm's UDP I/O board with the simulated arm inside",
    after_help = "Signals: SIGUSR1 presses the e-stop input, SIGUSR2 releases it (the latch \
                  then holds until a command with enables off); SIGINT/SIGTERM stop and flush \
                  the log. Times given in seconds (--estop-at, --reboot-at, \
                  --bad-version-at, --duration) are run time since start, which equals board \
                  time until a reboot. Protocol: docs/hardware-protocol.md."
)]
struct Cli {
    /// Model parameters in params/model.yaml's keys (default: the built-in model, equal to
    /// params/model.yaml).
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Board calibration in params/hardware.yaml's keys (default: the built-in values,
    /// equal to params/hardware.yaml).
    #[arg(long, value_name = "FILE")]
    hardware: Option<PathBuf>,
    /// UDP address to listen on.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:7300")]
    bind: SocketAddr,
    /// Also send every sensor packet here (besides the address the last well-formed
    /// command came from).
    #[arg(long, value_name = "ADDR")]
    peer: Option<SocketAddr>,
    /// Sensor packet rate [Hz].
    #[arg(
        long,
        value_name = "HZ",
        default_value_t = 250.0,
        allow_negative_numbers = true
    )]
    rate: f64,
    /// Stop by itself after this much run time [s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration: Option<f64>,

    /// Initial joint angle [rad].
    #[arg(
        long,
        value_name = "RAD",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    initial_angle: f64,
    /// Initial joint velocity [rad/s].
    #[arg(
        long,
        value_name = "RAD/S",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    initial_velocity: f64,
    /// Initial PAM pressure [MPa].
    #[arg(
        long,
        value_name = "MPA",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    initial_pressure: f64,
    /// RK4 sub-steps of the simulation per period.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 4,
        allow_negative_numbers = true
    )]
    substeps: usize,
    /// The simulated motor's torque limit [N m].
    #[arg(
        long,
        value_name = "NM",
        default_value_t = 300.0,
        allow_negative_numbers = true
    )]
    motor_limit: f64,
    /// Supply pressure the supply sensor reads [MPa].
    #[arg(
        long,
        value_name = "MPA",
        default_value_t = 0.7,
        allow_negative_numbers = true
    )]
    supply_pressure: f64,
    /// The lower limit switch is made at or below this angle [rad].
    #[arg(long, value_name = "RAD", default_value_t = -3.5, allow_negative_numbers = true)]
    limit_low: f64,
    /// The upper limit switch is made at or above this angle [rad].
    #[arg(
        long,
        value_name = "RAD",
        default_value_t = 6.6,
        allow_negative_numbers = true
    )]
    limit_high: f64,

    /// Board watchdog: no valid command for this long vents the PAM, disables the driver
    /// and latches [ms] (10 periods at 250 Hz: random loss of 10 % each way does not trip it)
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 40.0,
        allow_negative_numbers = true
    )]
    watchdog_ms: f64,
    /// A command answering a sensor packet more than this many packets older than the
    /// newest is stale (ignored, counted, BAD_COMMAND).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 3,
        allow_negative_numbers = true
    )]
    max_command_age: u32,
    /// Transport delay from a command's arrival to its taking effect [ms].
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    delay_ms: f64,
    /// A/D noise standard deviation on the load cell and pressure sensors [counts].
    #[arg(
        long,
        value_name = "COUNTS",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    adc_noise: f64,
    /// Seed of the A/D noise and of every fault injection.
    #[arg(
        long,
        value_name = "N",
        default_value_t = 1,
        allow_negative_numbers = true
    )]
    seed: u64,
    /// Press the e-stop input at this run time [s].
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    estop_at: Option<f64>,
    /// Release the e-stop this long after --estop-at [s] (default: held).
    #[arg(
        long,
        value_name = "S",
        requires = "estop_at",
        allow_negative_numbers = true
    )]
    estop_for: Option<f64>,
    /// Reboot the board at this run time [s]: sequence and board time restart at 0,
    /// BOOTED, outputs safe, watchdog latched.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    reboot_at: Option<f64>,

    /// Drop packets with this probability (seeded).
    #[arg(
        long,
        value_name = "P",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    loss: f64,
    /// Which packets --loss drops: sensor packets out, commands in, or both.
    #[arg(long, value_enum, value_name = "DIR", default_value = "both")]
    loss_direction: LossArg,
    /// Delay each sensor packet by a uniform 0..J [ms].
    #[arg(
        long,
        value_name = "J",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    jitter_ms: f64,
    /// Stall (send no sensor packets) every S seconds of run time, for --stall-ms.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    stall_every: Option<f64>,
    /// Length of each stall [ms].
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 20.0,
        allow_negative_numbers = true
    )]
    stall_ms: f64,
    /// Send a sensor packet twice with this probability.
    #[arg(
        long,
        value_name = "P",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    duplicate: f64,
    /// Swap a sensor packet with the next one with this probability.
    #[arg(
        long,
        value_name = "P",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    reorder: f64,
    /// Flip a byte of a sensor packet (so its CRC fails) with this probability.
    #[arg(
        long,
        value_name = "P",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    corrupt: f64,
    /// From this run time on send packets with the wrong protocol version [s].
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    bad_version_at: Option<f64>,
    /// How long the wrong version lasts [s].
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.5,
        allow_negative_numbers = true
    )]
    bad_version_for: f64,

    /// Advance the simulation only when the command answering the last sensor packet has
    /// arrived (or the timeout passed, which counts as a missed command): deterministic
    /// runs on a loaded machine. `--lockstep=false` (as a launch file passes it) is off.
    #[arg(long, num_args = 0..=1, default_value = "false", default_missing_value = "true", action = clap::ArgAction::Set)]
    lockstep: bool,
    /// How long a lockstep period waits for its answer [ms].
    #[arg(
        long,
        value_name = "MS",
        default_value_t = 200.0,
        allow_negative_numbers = true
    )]
    lockstep_timeout_ms: f64,
    /// Write one JSON line per period here (buffered; flushed on exit).
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum LossArg {
    Both,
    Out,
    In,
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

/// A flag's value must lie in a range.
fn check(flag: &str, value: f64, ok: bool, allowed: &str) -> Result<(), Failure> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(usage(format!("--{flag} {value}: must be {allowed}")))
    }
}

/// An error from a validated struct whose keys are flag names.
fn flag_error(e: ParamError) -> Failure {
    let key = match &e {
        ParamError::OutOfRange { key, .. } | ParamError::Inconsistent { key, .. } => key.clone(),
        _ => String::new(),
    };
    let flags = key
        .split(", ")
        .map(|k| format!("--{k}"))
        .collect::<Vec<_>>()
        .join(", ");
    usage(format!("{flags}: {e}"))
}

fn load<T>(
    flag: &str,
    path: &Option<PathBuf>,
    parse: impl Fn(&str) -> Result<T, ParamError>,
    default: T,
) -> Result<T, Failure> {
    match path {
        None => Ok(default),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| usage(format!("--{flag} {}: {e}", path.display())))?;
            parse(&text).map_err(|e| usage(format!("--{flag} {}: {e}", path.display())))
        }
    }
}

/// Everything the run needs, checked.
struct Setup {
    board: Board,
    link: Link,
    opts: RunOptions,
}

fn setup(cli: &Cli) -> Result<Setup, Failure> {
    let model = load(
        "model",
        &cli.model,
        ModelParams::from_yaml,
        ModelParams::default(),
    )?;
    let cal = load(
        "hardware",
        &cli.hardware,
        Calibration::from_yaml,
        Calibration::default(),
    )?;
    for (flag, v) in [
        ("initial-angle", cli.initial_angle),
        ("initial-velocity", cli.initial_velocity),
    ] {
        check(flag, v, true, "finite")?;
    }
    check(
        "initial-pressure",
        cli.initial_pressure,
        cli.initial_pressure >= 0.0,
        "finite and >= 0 MPa",
    )?;
    if !(1..=1000).contains(&cli.substeps) {
        return Err(usage(format!(
            "--substeps {}: must be in [1, 1000]",
            cli.substeps
        )));
    }
    check(
        "motor-limit",
        cli.motor_limit,
        cli.motor_limit > 0.0,
        "finite and > 0 N m",
    )?;
    if let Some(d) = cli.duration {
        check("duration", d, d > 0.0, "finite and > 0 s")?;
    }
    for (flag, v) in [
        ("estop-at", cli.estop_at),
        ("reboot-at", cli.reboot_at),
        ("bad-version-at", cli.bad_version_at),
    ] {
        if let Some(v) = v {
            check(flag, v, v >= 0.0, "finite and >= 0 s")?;
        }
    }
    if let Some(v) = cli.estop_for {
        check("estop-for", v, v > 0.0, "finite and > 0 s")?;
    }
    check(
        "bad-version-for",
        cli.bad_version_for,
        cli.bad_version_for > 0.0,
        "finite and > 0 s",
    )?;
    check(
        "jitter-ms",
        cli.jitter_ms,
        (0.0..=1000.0).contains(&cli.jitter_ms),
        "in [0, 1000] ms",
    )?;
    if let Some(every) = cli.stall_every {
        check("stall-every", every, every > 0.0, "finite and > 0 s")?;
        check(
            "stall-ms",
            cli.stall_ms,
            cli.stall_ms >= 0.0 && cli.stall_ms < every * 1e3,
            "finite, >= 0 and shorter than --stall-every",
        )?;
    }
    check(
        "lockstep-timeout-ms",
        cli.lockstep_timeout_ms,
        cli.lockstep_timeout_ms > 0.0 && cli.lockstep_timeout_ms <= 60_000.0,
        "in (0, 60000] ms",
    )?;
    if let Some(peer) = cli.peer {
        if peer.port() == 0 || peer.ip().is_unspecified() {
            return Err(usage(format!(
                "--peer {peer}: must be a reachable address with a port"
            )));
        }
    }

    let board_cfg = BoardConfig {
        rate_hz: cli.rate,
        watchdog_ms: cli.watchdog_ms,
        max_command_age: cli.max_command_age,
        delay_ms: cli.delay_ms,
        adc_noise: cli.adc_noise,
        seed: cli.seed,
        supply_mpa: cli.supply_pressure,
        limit_low: cli.limit_low,
        limit_high: cli.limit_high,
    };
    board_cfg.validate().map_err(flag_error)?;
    let us = |s: f64| (s * 1e6).round() as u64;
    let link_cfg = LinkConfig {
        loss: cli.loss,
        loss_direction: match cli.loss_direction {
            LossArg::Both => LossDirection::Both,
            LossArg::Out => LossDirection::Outgoing,
            LossArg::In => LossDirection::Incoming,
        },
        jitter_us: us(cli.jitter_ms * 1e-3),
        duplicate: cli.duplicate,
        reorder: cli.reorder,
        corrupt: cli.corrupt,
        stall_every_us: cli.stall_every.map(us),
        stall_us: us(cli.stall_ms * 1e-3),
        bad_version_at_us: cli.bad_version_at.map(us),
        bad_version_for_us: us(cli.bad_version_for),
        seed: cli.seed,
    };
    link_cfg.validate().map_err(flag_error)?;
    let sim = SimConfig {
        substeps: cli.substeps,
        motor_limit: cli.motor_limit,
        initial_angle: cli.initial_angle,
        initial_velocity: cli.initial_velocity,
        initial_pressure: cli.initial_pressure,
        ..Default::default()
    };
    Ok(Setup {
        board: Board::new(&model, &sim, &cal, &board_cfg),
        link: Link::new(&link_cfg),
        opts: RunOptions {
            peer: cli.peer,
            lockstep: cli.lockstep,
            lockstep_timeout: Duration::from_secs_f64(cli.lockstep_timeout_ms * 1e-3),
            duration_s: cli.duration,
            estop_at_s: cli.estop_at,
            estop_for_s: cli.estop_for,
            reboot_at_s: cli.reboot_at,
        },
    })
}

/// SIGINT/SIGTERM request a stop, SIGUSR1/SIGUSR2 press/release the e-stop; returns once
/// the handlers are installed.
#[cfg(unix)]
fn install_signals(controls: &Controls) -> Result<(), Failure> {
    use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1, SIGUSR2};
    let failed = |e: std::io::Error| Failure {
        message: format!("cannot install signal handlers: {e}"),
        code: 1,
    };
    let mut signals =
        signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGUSR1, SIGUSR2]).map_err(failed)?;
    let controls = controls.clone();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            for s in signals.forever() {
                match s {
                    SIGUSR1 => controls.press_estop(),
                    SIGUSR2 => controls.release_estop(),
                    _ => controls.request_stop(),
                }
            }
        })
        .map_err(failed)?;
    Ok(())
}

#[cfg(not(unix))]
fn install_signals(_controls: &Controls) -> Result<(), Failure> {
    Ok(())
}

fn run_cli(cli: Cli) -> Result<(), Failure> {
    let Setup {
        mut board,
        mut link,
        opts,
    } = setup(&cli)?;
    let socket =
        UdpSocket::bind(cli.bind).map_err(|e| usage(format!("--bind {}: {e}", cli.bind)))?;
    let local = socket
        .local_addr()
        .map_err(|e| usage(format!("--bind {}: {e}", cli.bind)))?;
    let mut log = match &cli.log {
        None => None,
        Some(path) => Some(std::io::BufWriter::with_capacity(
            1 << 16,
            std::fs::File::create(path)
                .map_err(|e| usage(format!("--log {}: {e}", path.display())))?,
        )),
    };
    let controls = Controls::default();
    install_signals(&controls)?;
    println!(
        "pe_board_emulator: listening on udp {local}, {} Hz{}, peer {}, watchdog {} ms",
        cli.rate,
        if cli.lockstep { ", lockstep" } else { "" },
        cli.peer
            .map_or("learned from the first command".to_string(), |p| p
                .to_string()),
        cli.watchdog_ms
    );
    let _ = std::io::stdout().flush();

    let result = run(
        &mut board,
        &mut link,
        &socket,
        &opts,
        &controls,
        log.as_mut().map(|w| w as &mut dyn Write),
    );
    let flushed = log.as_mut().map_or(Ok(()), |w| w.flush());
    let counters = result.map_err(|e| Failure {
        message: e.to_string(),
        code: 1,
    })?;
    flushed.map_err(|e| Failure {
        message: format!("--log: {e}"),
        code: 1,
    })?;
    let b = board.counters();
    let rejected = b.rejected_length
        + b.rejected_magic
        + b.rejected_version
        + b.rejected_kind
        + b.rejected_crc
        + b.stale;
    eprintln!(
        "pe_board_emulator: stopped after {} periods ({:.3} s): {} commands accepted, {rejected} \
         rejected (crc {}, version {}, length {}, stale {}), {} duplicates, {} out of order; \
         {} watchdog trips; {} datagrams sent",
        counters.periods,
        board.run_time_us() as f64 * 1e-6,
        b.accepted,
        b.rejected_crc,
        b.rejected_version,
        b.rejected_length,
        b.stale,
        b.duplicates,
        b.out_of_order,
        b.watchdog_trips,
        counters.sent
    );
    Ok(())
}

fn main() -> ExitCode {
    // Started by a launch file as a node, it gets `--ros-args ...` after its own flags: the
    // emulator is no ROS node, so those are ignored.
    let argv: Vec<String> = std::env::args().take_while(|a| a != "--ros-args").collect();
    let cli = match pe_hybrid_nodes::cli::parse::<Cli>(argv) {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    match run_cli(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
