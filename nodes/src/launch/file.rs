//! The ROS 2 YAML launch format, the subset used here:
//!
//! ```yaml
//! launch:
//! - arg: {name: lockstep, default: "false"}
//! - node:
//!     pkg: pe_hybrid
//!     exec: plant_bridge
//!     name: plant_bridge          # optional
//!     namespace: /pe_arm          # optional
//!     respawn: "false"            # optional
//!     if: "$(var record)"         # optional: started only if true
//!     param:
//!     - {from: "$(find-pkg-share pe_hybrid)/params/pe_arm.yaml"}
//!     - {name: lockstep, value: "$(var lockstep)"}
//!     remap:
//!     - {from: joint_states, to: /other/joint_states}
//!     args: "extra arguments"     # optional
//! ```
//! Substitutions: `$(var NAME)`, `$(find-pkg-share pe_hybrid)` (the directory holding
//! `params/` and `launch_scripts/`), and `$(equals A B)` / `$(not-equals A B)` (`true` or
//! `false`, as ROS 2 Jazzy's launch has them); they nest.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Root {
    launch: Vec<Entry>,
}

/// One list item: `- arg: ...` or `- node: ...`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    #[serde(default)]
    arg: Option<ArgDecl>,
    #[serde(default)]
    node: Option<RawNode>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ArgDecl {
    name: String,
    #[serde(default)]
    default: Option<String>,
    #[serde(default)]
    description: Option<String>,
    /// The values the argument may take, as ROS 2 launch spells them
    /// (`choice: [{value: a}, {value: b}]`) and checks them.
    #[serde(default)]
    choice: Option<Vec<Choice>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Choice {
    value: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParam {
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    value: Option<yaml_serde::Value>,
    #[serde(default)]
    from: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRemap {
    from: String,
    to: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNode {
    pkg: String,
    exec: String,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    namespace: Option<String>,
    #[serde(default)]
    respawn: Option<yaml_serde::Value>,
    #[serde(default)]
    param: Vec<RawParam>,
    #[serde(default)]
    remap: Vec<RawRemap>,
    #[serde(default)]
    args: Option<String>,
    #[serde(default)]
    output: Option<String>,
    #[serde(default, rename = "if")]
    condition: Option<yaml_serde::Value>,
}

/// One node to start.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSpec {
    pub exec: String,
    pub name: String,
    pub namespace: Option<String>,
    pub respawn: bool,
    /// The ROS arguments, ready for argv after the executable.
    pub argv: Vec<String>,
}

/// A parsed launch file.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchFile {
    pub nodes: Vec<NodeSpec>,
    /// Declared arguments with their values.
    pub args: BTreeMap<String, String>,
}

fn scalar(v: &yaml_serde::Value) -> String {
    match v {
        yaml_serde::Value::String(s) => s.clone(),
        other => yaml_serde::to_string(other)
            .unwrap_or_default()
            .trim()
            .to_string(),
    }
}

fn substitute(text: &str, args: &BTreeMap<String, String>, share: &Path) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find("$(") {
        out.push_str(&rest[..i]);
        // The matching parenthesis: substitutions nest (`$(equals $(var a) b)`).
        let mut depth = 0usize;
        let mut end = None;
        for (j, c) in rest[i..].char_indices() {
            match c {
                '(' => depth += 1,
                ')' => {
                    depth -= 1;
                    if depth == 0 {
                        end = Some(i + j);
                        break;
                    }
                }
                _ => {}
            }
        }
        let end = end.ok_or_else(|| format!("unclosed substitution in `{text}`"))?;
        let inner = substitute(rest[i + 2..end].trim(), args, share)?;
        let words: Vec<&str> = inner.split_whitespace().collect();
        match words.as_slice() {
            ["var", name] => out.push_str(
                args.get(*name)
                    .ok_or_else(|| format!("`$(var {name})`: no launch argument `{name}`"))?,
            ),
            ["find-pkg-share", "pe_hybrid"] => out.push_str(&share.display().to_string()),
            ["equals", a, b] => out.push_str(if a == b { "true" } else { "false" }),
            ["not-equals", a, b] => out.push_str(if a != b { "true" } else { "false" }),
            _ => return Err(format!("unsupported substitution `$({inner})`")),
        }
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

impl LaunchFile {
    /// Parses launch-file text; `overrides` are `name:=value` launch arguments and `share`
    /// is what `$(find-pkg-share pe_hybrid)` stands for.
    pub fn parse(
        text: &str,
        overrides: &BTreeMap<String, String>,
        share: &Path,
    ) -> Result<Self, String> {
        let root: Root = yaml_serde::from_str(text).map_err(|e| e.to_string())?;
        let mut args = BTreeMap::new();
        for e in &root.launch {
            if e.arg.is_some() == e.node.is_some() {
                return Err("each launch entry must be exactly one of `arg:` or `node:`".into());
            }
            if let Some(a) = &e.arg {
                let _ = &a.description;
                let v = overrides
                    .get(&a.name)
                    .cloned()
                    .or_else(|| a.default.clone());
                let v = v.ok_or_else(|| {
                    format!(
                        "launch argument `{}` has no default: give `{}:=VALUE`",
                        a.name, a.name
                    )
                })?;
                let v = substitute(&v, &args, share)?;
                if let Some(choices) = &a.choice {
                    if !choices.iter().any(|c| c.value == v) {
                        let list: Vec<&str> = choices.iter().map(|c| c.value.as_str()).collect();
                        return Err(format!(
                            "launch argument `{}:={v}` is not one of: {}",
                            a.name,
                            list.join(", ")
                        ));
                    }
                }
                args.insert(a.name.clone(), v);
            }
        }
        if let Some(unknown) = overrides.keys().find(|k| !args.contains_key(*k)) {
            return Err(format!(
                "unknown launch argument `{unknown}` (declared: {})",
                args.keys().cloned().collect::<Vec<_>>().join(", ")
            ));
        }
        let mut nodes = vec![];
        for e in root.launch {
            let Some(n) = e.node else { continue };
            if n.pkg != "pe_hybrid" {
                return Err(format!(
                    "node `{}`: package `{}` is not pe_hybrid",
                    n.exec, n.pkg
                ));
            }
            let _ = &n.output;
            let sub = |s: &str| substitute(s, &args, share);
            if let Some(c) = &n.condition {
                match sub(&scalar(c))?.trim() {
                    "true" | "True" | "1" => {}
                    "false" | "False" | "0" => continue,
                    other => {
                        return Err(format!(
                            "node `{}`: `if: {other}` is not true or false",
                            n.exec
                        ))
                    }
                }
            }
            let name = match &n.name {
                Some(s) => sub(s)?,
                None => n.exec.clone(),
            };
            let mut argv = vec![
                "--ros-args".to_string(),
                "-r".into(),
                format!("__node:={name}"),
            ];
            let namespace = match &n.namespace {
                Some(ns) => {
                    let ns = sub(ns)?;
                    argv.extend(["-r".into(), format!("__ns:={ns}")]);
                    Some(ns)
                }
                None => None,
            };
            for p in &n.param {
                match (&p.from, &p.name, &p.value) {
                    (Some(f), None, None) => argv.extend(["--params-file".into(), sub(f)?]),
                    (None, Some(name), Some(v)) => {
                        argv.extend(["-p".into(), format!("{}:={}", sub(name)?, sub(&scalar(v))?)])
                    }
                    _ => {
                        return Err(format!(
                            "node `{name}`: a param needs either `from:` or `name:` and `value:`"
                        ))
                    }
                }
            }
            for r in &n.remap {
                argv.extend(["-r".into(), format!("{}:={}", sub(&r.from)?, sub(&r.to)?)]);
            }
            if let Some(extra) = &n.args {
                let extra = sub(extra)?;
                argv.splice(0..0, extra.split_whitespace().map(String::from));
            }
            let respawn = match &n.respawn {
                None => false,
                Some(v) => matches!(sub(&scalar(v))?.as_str(), "true" | "True"),
            };
            nodes.push(NodeSpec {
                exec: n.exec,
                name,
                namespace,
                respawn,
                argv,
            });
        }
        Ok(Self { nodes, args })
    }

    /// Reads and parses a launch file; `$(find-pkg-share pe_hybrid)` is the parent of the
    /// file's directory.
    pub fn load(path: &Path, overrides: &BTreeMap<String, String>) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let share: PathBuf = path
            .canonicalize()
            .ok()
            .and_then(|p| p.parent().and_then(|d| d.parent()).map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."));
        Self::parse(&text, overrides, &share).map_err(|e| format!("{}: {e}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_launch_file_parses() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch_scripts/pe_arm.launch.yaml");
        let mut o = BTreeMap::new();
        o.insert("lockstep".to_string(), "true".to_string());
        let lf = LaunchFile::load(&path, &o).unwrap();
        let execs: Vec<&str> = lf.nodes.iter().map(|n| n.exec.as_str()).collect();
        assert_eq!(
            execs,
            [
                "plant_bridge",
                "pam_converter",
                "motor_stabilizer",
                "planner"
            ]
        );
        let plant = &lf.nodes[0];
        assert!(
            plant.argv.iter().any(|a| a.ends_with("params/pe_arm.yaml")),
            "{:?}",
            plant.argv
        );
        assert!(
            plant
                .argv
                .iter()
                .any(|a| a.ends_with("params/pe_arm_lockstep.yaml")),
            "{:?}",
            plant.argv
        );
        assert!(plant.argv.contains(&"__ns:=/pe_arm".to_string()));

        // record:=true puts the recorder first, with its bag directory.
        o.insert("record".to_string(), "true".to_string());
        o.insert("bag".to_string(), "/tmp/b".to_string());
        let lf = LaunchFile::load(&path, &o).unwrap();
        assert_eq!(lf.nodes[0].exec, "recorder");
        assert!(lf.nodes[0].argv.contains(&"output:=/tmp/b".to_string()));
        assert_eq!(lf.nodes.len(), 5);
        o.insert("record".to_string(), "maybe".to_string());
        assert!(LaunchFile::load(&path, &o).unwrap_err().contains("maybe"));
    }

    #[test]
    fn one_side_of_a_two_machine_deployment() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch_scripts/pe_arm.launch.yaml");
        let execs = |pairs: &[(&str, &str)]| -> Result<Vec<String>, String> {
            let o: BTreeMap<String, String> = pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            Ok(LaunchFile::load(&path, &o)?
                .nodes
                .into_iter()
                .map(|n| n.exec)
                .collect())
        };
        assert_eq!(
            execs(&[("side", "robot")]).unwrap(),
            ["plant_bridge", "pam_converter", "motor_stabilizer"]
        );
        assert_eq!(
            execs(&[("side", "robot"), ("plant", "emulator")]).unwrap(),
            [
                "pe_board_emulator",
                "plant_bridge",
                "pam_converter",
                "motor_stabilizer"
            ]
        );
        assert_eq!(
            execs(&[("side", "workstation"), ("record", "true")]).unwrap(),
            ["recorder", "planner"]
        );
        let e = execs(&[("side", "laptop")]).unwrap_err();
        assert!(
            e.contains("side:=laptop") && e.contains("workstation"),
            "{e}"
        );
    }

    #[test]
    fn nested_equals_substitutions() {
        let args: BTreeMap<String, String> = [("plant".to_string(), "emulator".to_string())].into();
        let share = Path::new("/s");
        let sub = |t: &str| substitute(t, &args, share);
        assert_eq!(sub("$(equals $(var plant) emulator)").unwrap(), "true");
        assert_eq!(sub("$(equals $(var plant) sim)").unwrap(), "false");
        assert_eq!(sub("$(not-equals $(var plant) sim)").unwrap(), "true");
        assert_eq!(
            sub("$(find-pkg-share pe_hybrid)/params/plant_$(var plant).yaml").unwrap(),
            "/s/params/plant_emulator.yaml"
        );
        assert!(sub("$(equals $(var plant) emulator").is_err());
        assert!(sub("$(equals a)").unwrap_err().contains("unsupported"));
    }

    #[test]
    fn substitutions_and_errors() {
        let text = "launch:\n- arg: {name: ns, default: /a}\n- node:\n    pkg: pe_hybrid\n    exec: planner\n    namespace: $(var ns)\n    param:\n    - {name: max_duration, value: 12.5}\n    - {from: $(find-pkg-share pe_hybrid)/p.yaml}\n    remap:\n    - {from: joint_states, to: /js}\n";
        let lf = LaunchFile::parse(text, &BTreeMap::new(), Path::new("/share")).unwrap();
        let argv = &lf.nodes[0].argv;
        assert!(argv.contains(&"__ns:=/a".to_string()));
        assert!(argv.contains(&"max_duration:=12.5".to_string()));
        assert!(argv.contains(&"/share/p.yaml".to_string()));
        assert!(argv.contains(&"joint_states:=/js".to_string()));
        let mut o = BTreeMap::new();
        o.insert("bogus".to_string(), "1".to_string());
        assert!(LaunchFile::parse(text, &o, Path::new("/"))
            .unwrap_err()
            .contains("bogus"));
        assert!(LaunchFile::parse(
            &text.replace("$(var ns)", "$(var nope)"),
            &BTreeMap::new(),
            Path::new("/")
        )
        .unwrap_err()
        .contains("nope"));
    }
}
