//! `pe_bag`: look into, replay and plot rosbag2 bags (MCAP or sqlite3; ours, `ros2 bag`'s
//! or `rosbags`').
//!
//!   pe_bag info BAG [--json]
//!   pe_bag play BAG [--rate R | --fast] [--remap FROM:=TO]... [--topics T...] [--ros-args ...]
//!   pe_bag plot BAG [-o PREFIX]        writes PREFIX.png and PREFIX.svg (default: BAG_plot)
//!   pe_bag typehash [TYPE...]          the RIHS01 hashes bags record (default: every type known)
//!   pe_bag reindex BAG                 repairs a bag its recorder did not close, and its metadata
//!
//! Exit codes: 0 done, 2 bad arguments or an unreadable bag, 1 a failure while playing.

use clap::{Parser, Subcommand};
use pe_hybrid_nodes::bag::{msgdefs, typehash, BagReader};
use pe_hybrid_nodes::nodes::player::{self, PlayOptions};
use pe_hybrid_nodes::nodes::{run_main, NodeError};
use pe_hybrid_nodes::report::{bag_series, plot};
use pe_hybrid_nodes::ros::args::RosArgs;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "pe_bag",
    about = "Look into, replay and plot rosbag2 bags of the pe_hybrid suite"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Storage, files, duration, and per topic its type and message count.
    Info {
        bag: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Publish the bag's messages on their topics.
    Play {
        bag: PathBuf,
        /// Speed factor on the recorded timing.
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// As fast as possible (ignores --rate).
        #[arg(long)]
        fast: bool,
        /// Rename a topic: FROM:=TO (absolute names); repeatable.
        #[arg(long, value_parser = player::parse_remap)]
        remap: Vec<(String, String)>,
        /// Only these topics (absolute names as recorded).
        #[arg(long, num_args = 1..)]
        topics: Vec<String>,
        /// Wait this long for subscribers before the first message [s].
        #[arg(long, default_value_t = 1.0)]
        delay: f64,
        /// Keep publishing entities alive this long after the last message [s].
        #[arg(long, default_value_t = 1.0)]
        linger: f64,
        /// Print the summary as one JSON line.
        #[arg(long)]
        json: bool,
    },
    /// Angle against reference, PAM and motor torque, commanded against measured pressure.
    Plot {
        bag: PathBuf,
        /// Output path without extension (default: the bag's path + `_plot`).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// The RIHS01 type hash (REP 2011) this suite records for each message type, one
    /// `TYPE HASH` line each: the given types (`pkg/msg/Name`), or every type it knows.
    Typehash { types: Vec<String> },
    /// Repair a bag whose recorder was killed or lost power, as `ros2 bag reindex` does:
    /// rewrites `metadata.yaml` from what the files hold, ends an MCAP file that stops early
    /// after its last complete chunk (with its summary and footer), folds a sqlite3 file's
    /// write-ahead log in.
    Reindex { bag: PathBuf },
}

fn reindex(bag: &Path) -> Result<(), NodeError> {
    let r = pe_hybrid_nodes::bag::reindex::reindex(bag)
        .map_err(|e| NodeError::Config(e.to_string()))?;
    for f in &r.files {
        match &f.repaired {
            Some(why) => println!(
                "repaired:  {} ({} messages): {why}",
                f.path.display(),
                f.messages
            ),
            None => println!("whole:     {} ({} messages)", f.path.display(), f.messages),
        }
    }
    let info = &r.metadata.rosbag2_bagfile_information;
    println!(
        "reindexed: {} ({} messages in {} file(s); metadata.yaml written)",
        bag.display(),
        info.message_count,
        info.files.len()
    );
    Ok(())
}

fn typehash(types: &[String]) -> Result<(), NodeError> {
    let all: Vec<String> = if types.is_empty() {
        msgdefs::ALL.iter().map(|d| d.name.to_string()).collect()
    } else {
        types.to_vec()
    };
    for t in &all {
        println!("{t} {}", typehash::rihs01(t).map_err(NodeError::Config)?);
    }
    Ok(())
}

fn info(bag: &Path, json: bool) -> Result<(), NodeError> {
    let mut r = BagReader::open(bag).map_err(|e| NodeError::Config(e.to_string()))?;
    let mut counts: Vec<u64> = vec![];
    let mut span = (u64::MAX, 0u64);
    let n = r
        .for_each(|topics, m| {
            counts.resize(topics.len(), 0);
            counts[m.topic] += 1;
            span = (span.0.min(m.log_time), span.1.max(m.log_time));
        })
        .map_err(|e| NodeError::Config(e.to_string()))?;
    counts.resize(r.topics.len(), 0);
    let seconds = if n > 0 {
        (span.1 - span.0) as f64 * 1e-9
    } else {
        0.0
    };
    if json {
        let topics: Vec<_> = r
            .topics
            .iter()
            .zip(&counts)
            .map(|(t, c)| serde_json::json!({"name": t.name, "type": t.type_name, "count": c, "type_hash": t.type_hash}))
            .collect();
        let files: Vec<String> = r.files.iter().map(|f| f.display().to_string()).collect();
        println!(
            "{}",
            serde_json::json!({"bag": bag.display().to_string(), "storage": r.storage.identifier(),
                "files": files, "messages": n, "duration": seconds, "topics": topics,
                "damage": r.damage})
        );
    } else {
        println!("bag:       {}", bag.display());
        println!("storage:   {}", r.storage.identifier());
        for f in &r.files {
            println!("file:      {}", f.display());
        }
        println!("duration:  {seconds:.3} s");
        println!("messages:  {n}");
        for (t, c) in r.topics.iter().zip(&counts) {
            println!("topic:     {} | {} | {c} messages", t.name, t.type_name);
        }
        for d in &r.damage {
            println!("damaged:   {d}");
        }
    }
    Ok(())
}

fn plot_bag(bag: &Path, output: Option<PathBuf>) -> Result<(), NodeError> {
    let mut r = BagReader::open(bag).map_err(|e| NodeError::Config(e.to_string()))?;
    let series = bag_series::series_from_bag(&mut r).map_err(NodeError::Config)?;
    for d in &r.damage {
        eprintln!("warning: {d}");
    }
    let prefix = output.unwrap_or_else(|| {
        let name = bag
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        bag.with_file_name(format!("{name}_plot"))
    });
    for ext in ["png", "svg"] {
        let path = prefix.with_extension(ext);
        plot::draw(&path, &series).map_err(|e| NodeError::Runtime(e.to_string()))?;
        println!("plot: {}", path.display());
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let (own, ros_args) = RosArgs::split(std::env::args().collect());
    let cli = match pe_hybrid_nodes::cli::parse::<Cli>(own) {
        Ok(c) => c,
        Err(code) => return code,
    };
    run_main(|| async move {
        match cli.command {
            Command::Info { bag, json } => info(&bag, json),
            Command::Plot { bag, output } => plot_bag(&bag, output),
            Command::Typehash { types } => typehash(&types),
            Command::Reindex { bag } => reindex(&bag),
            Command::Play {
                bag,
                rate,
                fast,
                remap,
                topics,
                delay,
                linger,
                json,
            } => {
                let args = ros_args.map_err(|e| NodeError::Config(e.to_string()))?;
                let opts = PlayOptions {
                    rate: (!fast).then_some(rate),
                    remaps: remap,
                    topics,
                    delay,
                    linger,
                };
                let report = player::play(&bag, &opts, &args).await?;
                if json {
                    println!("{}", serde_json::to_string(&report).unwrap_or_default());
                } else {
                    println!(
                        "played {} messages from {} in {:.2} s{}",
                        report.published,
                        report.bag,
                        report.seconds,
                        if report.interrupted {
                            " (interrupted)"
                        } else {
                            ""
                        }
                    );
                    for (name, n) in &report.topics {
                        println!("  {name}: {n}");
                    }
                    for (name, ty) in &report.skipped {
                        println!("  skipped {name} ({ty}): not a type of the suite");
                    }
                }
                Ok(())
            }
        }
    })
}
