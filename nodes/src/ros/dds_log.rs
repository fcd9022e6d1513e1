//! The DDS stack's own log on the node's stderr. rustdds and ros2-client report through the
//! `log` crate; without a logger, what they say (a reply sent before the client's reader
//! matched, a malformed packet, a discovery failure) is dropped. `install` prints their
//! records as ROS 2 console lines, `[WARN] [plant_bridge] [dds rustdds::...]: ...`, at the
//! level `PE_HYBRID_DDS_LOG` names (`off`, `error`, the default, `warn`, `info`, `debug`,
//! `trace`; per target as `RUST_LOG` spells it: `error,ros2_client=info`), and at most
//! [`LINES_PER_SECOND`] a second: a flood is counted, not printed. The default is `error`:
//! rustdds warns in normal running (a datagram over 1500 bytes, a builtin reader without
//! locators: some 1400 lines in the 3-minute demo), and has logged no error there.

use log::{Level, LevelFilter, Log, Metadata, Record};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The environment variable with the level.
pub const LEVEL_VAR: &str = "PE_HYBRID_DDS_LOG";

/// Lines printed per second at most; the rest are counted and the count printed.
pub const LINES_PER_SECOND: u32 = 20;

/// What `PE_HYBRID_DDS_LOG` asks for: a default level, and levels for targets (module paths)
/// that start with a prefix, as `RUST_LOG` spells them: `warn,ros2_client=info`.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    pub default: LevelFilter,
    /// (target prefix, level), the longest prefix first.
    pub targets: Vec<(String, LevelFilter)>,
}

impl Filter {
    /// The level for records of `target`.
    pub fn level_for(&self, target: &str) -> LevelFilter {
        self.targets
            .iter()
            .find(|(prefix, _)| target.starts_with(prefix.as_str()))
            .map_or(self.default, |(_, l)| *l)
    }

    /// The most verbose level anything passes at.
    pub fn max(&self) -> LevelFilter {
        self.targets
            .iter()
            .map(|(_, l)| *l)
            .fold(self.default, std::cmp::max)
    }
}

/// `PE_HYBRID_DDS_LOG` parsed (`None` or empty: `error`). A bad item is an error naming it and
/// the levels.
pub fn parse_filter(value: Option<&str>) -> Result<Filter, String> {
    let mut f = Filter {
        default: LevelFilter::Error,
        targets: vec![],
    };
    let level = |item: &str, v: &str| {
        v.trim().parse::<LevelFilter>().map_err(|_| {
            format!("{LEVEL_VAR}: `{item}` does not name a log level (off, error, warn, info, debug, trace)")
        })
    };
    for item in value
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .filter(|i| !i.is_empty())
    {
        match item.split_once('=') {
            Some((target, v)) if !target.trim().is_empty() => {
                f.targets.push((target.trim().to_string(), level(item, v)?))
            }
            Some(_) => return Err(format!("{LEVEL_VAR}: `{item}` names no target")),
            None => f.default = level(item, item)?,
        }
    }
    f.targets.sort_by_key(|(t, _)| std::cmp::Reverse(t.len()));
    Ok(f)
}

/// Lines allowed in the current one-second window, and those held back.
struct Budget {
    window: Instant,
    printed: u32,
    suppressed: u64,
}

impl Budget {
    /// `Some(held back before)` when a line may be printed now.
    fn take(&mut self, now: Instant) -> Option<u64> {
        if now.duration_since(self.window) >= Duration::from_secs(1) {
            self.window = now;
            self.printed = 0;
        }
        if self.printed >= LINES_PER_SECOND {
            self.suppressed += 1;
            return None;
        }
        self.printed += 1;
        Some(std::mem::take(&mut self.suppressed))
    }
}

struct DdsLog {
    filter: Filter,
    node: String,
    budget: Mutex<Budget>,
}

fn tag(level: Level) -> &'static str {
    match level {
        Level::Error => "ERROR",
        Level::Warn => "WARN",
        Level::Info => "INFO",
        Level::Debug => "DEBUG",
        Level::Trace => "TRACE",
    }
}

/// One console line of a record.
pub fn line(node: &str, level: Level, target: &str, message: &str) -> String {
    format!("[{}] [{node}] [dds {target}]: {message}", tag(level))
}

impl Log for DdsLog {
    fn enabled(&self, m: &Metadata) -> bool {
        m.level() <= self.filter.level_for(m.target())
    }

    fn log(&self, r: &Record) {
        if !self.enabled(r.metadata()) {
            return;
        }
        let held = match self.budget.lock() {
            Ok(mut b) => b.take(Instant::now()),
            Err(_) => Some(0),
        };
        let Some(held) = held else { return };
        if held > 0 {
            eprintln!(
                "[WARN] [{}] [dds]: {held} DDS log lines not printed (over {LINES_PER_SECOND} a second)",
                self.node
            );
        }
        eprintln!(
            "{}",
            line(&self.node, r.level(), r.target(), &r.args().to_string())
        );
    }

    fn flush(&self) {}
}

/// Installs the logger for the process `node` (its executable's name); a logger already
/// installed is left as it is. A bad `PE_HYBRID_DDS_LOG` is an error naming it, and the
/// logger is installed at `error` all the same.
pub fn install(node: &str) -> Result<(), String> {
    let parsed = parse_filter(std::env::var(LEVEL_VAR).ok().as_deref());
    let filter = parsed.clone().unwrap_or(Filter {
        default: LevelFilter::Error,
        targets: vec![],
    });
    let max = filter.max();
    let logger = DdsLog {
        filter,
        node: node.to_string(),
        budget: Mutex::new(Budget {
            window: Instant::now(),
            printed: 0,
            suppressed: 0,
        }),
    };
    if log::set_boxed_logger(Box::new(logger)).is_ok() {
        log::set_max_level(max);
    }
    parsed.map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_from_the_environment() {
        let default = parse_filter(None).unwrap();
        assert_eq!(
            default.level_for("rustdds::rtps::writer"),
            LevelFilter::Error
        );
        assert_eq!(parse_filter(Some(" ")).unwrap(), default);
        assert_eq!(parse_filter(Some("warn")).unwrap().max(), LevelFilter::Warn);
        assert_eq!(parse_filter(Some("OFF")).unwrap().max(), LevelFilter::Off);
        let f = parse_filter(Some("error, ros2_client=info, ros2_client::service=debug")).unwrap();
        assert_eq!(f.level_for("rustdds::discovery"), LevelFilter::Error);
        assert_eq!(f.level_for("ros2_client::node"), LevelFilter::Info);
        assert_eq!(
            f.level_for("ros2_client::service::server"),
            LevelFilter::Debug
        );
        assert_eq!(f.max(), LevelFilter::Debug);
        let e = parse_filter(Some("warn,rustdds=loud")).unwrap_err();
        assert!(
            e.contains("PE_HYBRID_DDS_LOG") && e.contains("`rustdds=loud`"),
            "{e}"
        );
        assert!(parse_filter(Some("=info"))
            .unwrap_err()
            .contains("names no target"));
    }

    #[test]
    fn a_flood_is_counted_not_printed() {
        let t0 = Instant::now();
        let mut b = Budget {
            window: t0,
            printed: 0,
            suppressed: 0,
        };
        for _ in 0..LINES_PER_SECOND {
            assert_eq!(b.take(t0), Some(0));
        }
        for _ in 0..5 {
            assert_eq!(b.take(t0 + Duration::from_millis(500)), None);
        }
        // The next window prints again, and says how many were held back.
        assert_eq!(b.take(t0 + Duration::from_millis(1000)), Some(5));
        assert_eq!(b.take(t0 + Duration::from_millis(1001)), Some(0));
    }

    #[test]
    fn a_line_as_ros_2_prints_it() {
        assert_eq!(
            line(
                "plant_bridge",
                Level::Warn,
                "rustdds::rtps::writer",
                "no reader"
            ),
            "[WARN] [plant_bridge] [dds rustdds::rtps::writer]: no reader"
        );
    }
}
