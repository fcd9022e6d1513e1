//! The ROS 2 command-line grammar: everything between `--ros-args` and `--` (or the end).
//!
//! Supported: `-r`/`--remap from:=to` (with `__node:=` and `__ns:=`, and the `node:` prefix
//! that limits a rule to one node), `-p`/`--param name:=value` (likewise), `--params-file
//! FILE`, `--log-level [name:=]LEVEL`, `-e`/`--enclave X` (accepted and ignored: no security
//! here), `--enable-rosout-logs`/`--disable-rosout-logs`, `--enable-stdout-logs`/
//! `--disable-stdout-logs`, `--enable-external-lib-logs`/`--disable-external-lib-logs`.

use std::path::PathBuf;

/// A remapping rule `from:=to`, optionally for one node only.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// A `-p name:=value` override (the value is YAML, as in ROS 2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamOverride {
    pub node: Option<String>,
    pub name: String,
    pub value: String,
}

/// What `--ros-args` said.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RosArgs {
    pub node_name: Option<String>,
    pub namespace: Option<String>,
    pub remaps: Vec<Remap>,
    pub params: Vec<ParamOverride>,
    pub params_files: Vec<PathBuf>,
    pub log_level: Option<String>,
    pub rosout_logs: bool,
    pub stdout_logs: bool,
    /// Arguments outside `--ros-args ... --`, in order.
    pub other: Vec<String>,
}

/// A malformed argument.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ArgError {
    #[error("`{flag}` needs a value")]
    MissingValue { flag: String },
    #[error("`{flag} {value}`: expected `name:=value`")]
    NoAssignment { flag: String, value: String },
    #[error("unknown ROS argument `{0}`")]
    Unknown(String),
    #[error("log level `{0}` is not one of debug, info, warn, error, fatal")]
    BadLogLevel(String),
}

/// Splits `[node:]name:=value`.
fn split_rule(flag: &str, rule: &str) -> Result<(Option<String>, String, String), ArgError> {
    let (lhs, value) = rule
        .split_once(":=")
        .ok_or_else(|| ArgError::NoAssignment {
            flag: flag.to_string(),
            value: rule.to_string(),
        })?;
    // `node:name` — but a name may itself start with `/` or `~` and never contains `:`.
    let (node, name) = match lhs.split_once(':') {
        Some((n, rest)) if !n.is_empty() => (Some(n.to_string()), rest.to_string()),
        _ => (None, lhs.to_string()),
    };
    Ok((node, name, value.to_string()))
}

const LEVELS: [&str; 5] = ["debug", "info", "warn", "error", "fatal"];

impl RosArgs {
    /// Parses a full argv (without the program name).
    pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<Self, ArgError> {
        let mut out = RosArgs {
            rosout_logs: true,
            stdout_logs: true,
            ..Default::default()
        };
        let mut it = args.into_iter();
        let mut in_ros = false;
        while let Some(a) = it.next() {
            if !in_ros {
                if a == "--ros-args" {
                    in_ros = true;
                } else {
                    out.other.push(a);
                }
                continue;
            }
            let mut value = |flag: &str| {
                it.next().ok_or_else(|| ArgError::MissingValue {
                    flag: flag.to_string(),
                })
            };
            match a.as_str() {
                "--" => in_ros = false,
                "--ros-args" => {}
                "-r" | "--remap" => {
                    let v = value(&a)?;
                    let (node, from, to) = split_rule(&a, &v)?;
                    match from.as_str() {
                        "__node" | "__name" => out.node_name = Some(to),
                        "__ns" => out.namespace = Some(to),
                        _ => out.remaps.push(Remap { node, from, to }),
                    }
                }
                "-p" | "--param" => {
                    let v = value(&a)?;
                    let (node, name, value) = split_rule(&a, &v)?;
                    out.params.push(ParamOverride { node, name, value });
                }
                "--params-file" => out.params_files.push(PathBuf::from(value(&a)?)),
                "--log-level" => {
                    let v = value(&a)?;
                    let level = v.rsplit(":=").next().unwrap_or(&v).to_lowercase();
                    if !LEVELS.contains(&level.as_str()) {
                        return Err(ArgError::BadLogLevel(v));
                    }
                    out.log_level = Some(level);
                }
                "-e" | "--enclave" => {
                    value(&a)?;
                }
                "--enable-rosout-logs" => out.rosout_logs = true,
                "--disable-rosout-logs" => out.rosout_logs = false,
                "--enable-stdout-logs" => out.stdout_logs = true,
                "--disable-stdout-logs" => out.stdout_logs = false,
                "--enable-external-lib-logs" | "--disable-external-lib-logs" => {}
                other => return Err(ArgError::Unknown(other.to_string())),
            }
        }
        Ok(out)
    }

    /// Splits a tool's argv (without the program name) into its own arguments, before
    /// `--ros-args`, and the parsed ROS arguments after it.
    pub fn split(argv: Vec<String>) -> (Vec<String>, Result<Self, ArgError>) {
        let at = argv
            .iter()
            .position(|a| a == "--ros-args")
            .unwrap_or(argv.len());
        let (own, ros) = argv.split_at(at);
        (own.to_vec(), Self::parse(ros.iter().cloned()))
    }

    /// The remaps that apply to node `name`.
    pub fn remaps_for<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Remap> + 'a {
        self.remaps
            .iter()
            .filter(move |r| r.node.as_deref().is_none_or(|n| n == name))
    }

    /// The `-p` overrides that apply to node `name`, in order.
    pub fn params_for<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a ParamOverride> + 'a {
        self.params
            .iter()
            .filter(move |p| p.node.as_deref().is_none_or(|n| n == name))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<RosArgs, ArgError> {
        RosArgs::parse(s.split_whitespace().map(String::from))
    }

    #[test]
    fn full_grammar() {
        let a = parse(
            "x --ros-args -r __node:=plan2 -r __ns:=/arm2 -r joint_states:=/js -r planner:~/plan:=/p \
             -p kp:=0.5 -p planner:preset:=paper-rad --params-file a.yaml --params-file b.yaml \
             --log-level debug -e /enc --disable-rosout-logs -- y",
        )
        .unwrap();
        assert_eq!(a.node_name.as_deref(), Some("plan2"));
        assert_eq!(a.namespace.as_deref(), Some("/arm2"));
        assert_eq!(
            a.remaps[0],
            Remap {
                node: None,
                from: "joint_states".into(),
                to: "/js".into()
            }
        );
        assert_eq!(a.remaps[1].node.as_deref(), Some("planner"));
        assert_eq!(a.remaps[1].from, "~/plan");
        assert_eq!(
            a.params[1],
            ParamOverride {
                node: Some("planner".into()),
                name: "preset".into(),
                value: "paper-rad".into()
            }
        );
        assert_eq!(a.params_files.len(), 2);
        assert_eq!(a.log_level.as_deref(), Some("debug"));
        assert!(!a.rosout_logs);
        assert_eq!(a.other, vec!["x", "y"]);
        assert_eq!(a.params_for("other").count(), 1);
        assert_eq!(a.remaps_for("other").count(), 1);
    }

    #[test]
    fn errors_name_the_argument() {
        assert_eq!(
            parse("--ros-args -p kp").unwrap_err(),
            ArgError::NoAssignment {
                flag: "-p".into(),
                value: "kp".into()
            }
        );
        assert_eq!(
            parse("--ros-args -r").unwrap_err(),
            ArgError::MissingValue { flag: "-r".into() }
        );
        assert_eq!(
            parse("--ros-args --bogus").unwrap_err(),
            ArgError::Unknown("--bogus".into())
        );
        assert!(matches!(
            parse("--ros-args --log-level loud"),
            Err(ArgError::BadLogLevel(_))
        ));
        assert_eq!(
            parse("--ros-args --log-level planner:=WARN")
                .unwrap()
                .log_level
                .as_deref(),
            Some("warn")
        );
    }
}
