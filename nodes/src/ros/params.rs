//! Typed, validated node parameters in the ROS 2 way.
//!
//! A node's parameters are one serde struct (defaults from `Default`). They come from, in
//! order: the defaults, each `--params-file` (the ROS 2 YAML layout: node keys such as
//! `planner`, `/pe_arm/planner` or the wildcard `/**`, each with `ros__parameters:`), and
//! each `-p name:=value`. Nested keys become dotted ROS parameter names (`pi.kp`). A key the
//! struct does not have is an error naming it; so is a value `validate` refuses. The same
//! rules run when a parameter is set at run time (`ros2 param set`).

use ros2_client::ParameterValue;
use serde::{de::DeserializeOwned, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use yaml_serde::{Mapping, Value};

/// Parameters by dotted name.
pub type Flat = BTreeMap<String, Value>;

/// A node's parameter struct.
pub trait NodeParams:
    Serialize + DeserializeOwned + Default + Clone + Send + Sync + 'static
{
    /// Checks every value; the message names the key and the allowed range.
    fn validate(&self) -> Result<(), String>;

    /// The dotted-key prefixes that may change while the node runs (they take effect on the
    /// next step). A run-time set of any other key is refused with a reason. Default: none.
    fn runtime_keys() -> &'static [&'static str] {
        &[]
    }
}

/// Refuses a run-time change to a key outside `P::runtime_keys()`, naming the key.
pub fn check_runtime_change<P: NodeParams>(old: &P, new: &P) -> Result<(), String> {
    let flat = |p: &P| -> Flat {
        let mut f = Flat::new();
        flatten("", &yaml_serde::to_value(p).unwrap_or(Value::Null), &mut f);
        f
    };
    let (a, b) = (flat(old), flat(new));
    let mutable = |k: &str| {
        P::runtime_keys()
            .iter()
            .any(|m| k == *m || k.starts_with(&format!("{m}.")))
    };
    for (k, v) in &b {
        if a.get(k) != Some(v) && !mutable(k) {
            return Err(format!(
                "parameter `{k}` cannot change while the node runs (restart it with the new value)"
            ));
        }
    }
    Ok(())
}

/// The parameters of a tool node that has none.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NoParams {}

impl NodeParams for NoParams {
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }
}

/// A parameter problem, naming the key (and file) at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter `{key}`{origin}")]
    Unknown { key: String, origin: String },
    #[error("parameter `{key}`{origin}: {message}")]
    BadValue {
        key: String,
        origin: String,
        message: String,
    },
    #[error("{0}")]
    Invalid(String),
    #[error("params file {path}: {message}")]
    File { path: String, message: String },
}

/// Flattens a YAML mapping into dotted names; sequences and scalars are leaves.
pub fn flatten(prefix: &str, value: &Value, out: &mut Flat) {
    match value {
        Value::Mapping(m) => {
            for (k, v) in m {
                let key = match k {
                    Value::String(s) => s.clone(),
                    other => yaml_serde::to_string(other)
                        .unwrap_or_default()
                        .trim()
                        .to_string(),
                };
                let name = if prefix.is_empty() {
                    key
                } else {
                    format!("{prefix}.{key}")
                };
                flatten(&name, v, out);
            }
        }
        leaf => {
            out.insert(prefix.to_string(), leaf.clone());
        }
    }
}

/// The inverse of [`flatten`].
pub fn unflatten(flat: &Flat) -> Value {
    let mut root = Mapping::new();
    for (name, v) in flat {
        let parts: Vec<&str> = name.split('.').collect();
        let mut node = &mut root;
        for p in &parts[..parts.len() - 1] {
            let entry = node
                .entry(Value::String(p.to_string()))
                .or_insert_with(|| Value::Mapping(Mapping::new()));
            if !entry.is_mapping() {
                *entry = Value::Mapping(Mapping::new());
            }
            node = entry.as_mapping_mut().expect("just made a mapping");
        }
        node.insert(Value::String(parts[parts.len() - 1].to_string()), v.clone());
    }
    Value::Mapping(root)
}

/// The flat defaults of `P`.
pub fn defaults<P: NodeParams>() -> Flat {
    let mut flat = Flat::new();
    flatten(
        "",
        &yaml_serde::to_value(P::default()).expect("params serialize"),
        &mut flat,
    );
    flat
}

/// Builds `P` from flat values, checking every key and value. A value of the wrong type or
/// not among a choice's names is refused naming its parameter.
pub fn build<P: NodeParams>(flat: &Flat) -> Result<P, ParamError> {
    let p: P = serde_path_to_error::deserialize(unflatten(flat)).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        if key.is_empty() || key == "." {
            ParamError::Invalid(inner.to_string())
        } else {
            ParamError::Invalid(format!("parameter `{key}`: {inner}"))
        }
    })?;
    p.validate().map_err(ParamError::Invalid)?;
    Ok(p)
}

/// Overlays `(key, value)` onto `flat`, refusing keys the defaults do not have.
pub fn overlay(flat: &mut Flat, key: &str, value: Value, origin: &str) -> Result<(), ParamError> {
    if !flat.contains_key(key) {
        // A whole sub-mapping given at once (`pi: {kp: 1}`) is flattened by the caller.
        return Err(ParamError::Unknown {
            key: key.to_string(),
            origin: origin.to_string(),
        });
    }
    let old = &flat[key];
    // `-p name:=` (nothing) for a string is the empty string, as in rclcpp.
    let value = if old.is_string() && value.is_null() {
        Value::String(String::new())
    } else {
        value
    };
    let same_kind = match (old, &value) {
        (Value::Null, _) => true, // an optional value
        (_, Value::Null) => old.is_null(),
        (Value::Bool(_), Value::Bool(_)) => true,
        (Value::Number(o), Value::Number(n)) => o.is_f64() || n.is_i64() || n.is_u64(),
        (Value::String(_), Value::String(_)) => true,
        (Value::Sequence(_), Value::Sequence(_)) => true,
        _ => false,
    };
    if !same_kind {
        let kind = |v: &Value| match v {
            Value::Bool(_) => "a boolean",
            Value::Number(n) if n.is_f64() => "a number",
            Value::Number(_) => "an integer",
            Value::String(_) => "a string",
            Value::Sequence(_) => "a list",
            _ => "a value of another type",
        };
        return Err(ParamError::BadValue {
            key: key.to_string(),
            origin: origin.to_string(),
            message: format!(
                "{} is {}, expected {}",
                yaml_serde::to_string(&value).unwrap_or_default().trim(),
                kind(&value),
                kind(old)
            ),
        });
    }
    flat.insert(key.to_string(), value);
    Ok(())
}

/// The `ros__parameters` of every entry of a params file that applies to the node, in file
/// order (`/**`, `/**/name`, `name`, `/ns/name`).
pub fn params_file_entries(
    text: &str,
    path: &Path,
    fq_node: &str,
    node: &str,
) -> Result<Vec<Flat>, ParamError> {
    let file_err = |message: String| ParamError::File {
        path: path.display().to_string(),
        message,
    };
    let doc: Value = yaml_serde::from_str(text).map_err(|e| file_err(e.to_string()))?;
    let top = doc
        .as_mapping()
        .ok_or_else(|| file_err("the top level must be a mapping of node names".into()))?;
    let mut out = vec![];
    for (k, v) in top {
        let key = k
            .as_str()
            .ok_or_else(|| file_err("node keys must be strings".into()))?;
        let applies = key == "/**"
            || key == node
            || key == fq_node
            || key.strip_prefix("/**/").is_some_and(|n| n == node)
            || key
                .strip_prefix('/')
                .is_some_and(|k| k == fq_node.trim_start_matches('/'));
        if !applies {
            continue;
        }
        let params = v
            .get("ros__parameters")
            .ok_or_else(|| file_err(format!("`{key}` has no `ros__parameters`")))?;
        let mut flat = Flat::new();
        flatten("", params, &mut flat);
        out.push(flat);
    }
    Ok(out)
}

/// A flat value as a ROS parameter value (`None` for null: not declared).
pub fn to_parameter_value(v: &Value) -> Option<ParameterValue> {
    Some(match v {
        Value::Bool(b) => ParameterValue::Boolean(*b),
        Value::Number(n) if n.is_i64() || n.is_u64() => {
            ParameterValue::Integer(n.as_i64().unwrap_or(i64::MAX))
        }
        Value::Number(n) => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        Value::String(s) => ParameterValue::String(s.clone()),
        Value::Sequence(items)
            if items.iter().all(|i| i.is_f64() || i.is_i64()) && !items.is_empty() =>
        {
            ParameterValue::DoubleArray(items.iter().filter_map(|i| i.as_f64()).collect())
        }
        Value::Sequence(items) if items.iter().all(|i| i.is_string()) => {
            ParameterValue::StringArray(
                items
                    .iter()
                    .filter_map(|i| i.as_str().map(String::from))
                    .collect(),
            )
        }
        _ => return None,
    })
}

/// A ROS parameter value as YAML.
pub fn from_parameter_value(p: &ParameterValue) -> Value {
    match p {
        ParameterValue::NotSet => Value::Null,
        ParameterValue::Boolean(b) => Value::Bool(*b),
        ParameterValue::Integer(i) => Value::Number((*i).into()),
        ParameterValue::Double(d) => Value::Number((*d).into()),
        ParameterValue::String(s) => Value::String(s.clone()),
        ParameterValue::DoubleArray(v) => {
            Value::Sequence(v.iter().map(|d| Value::Number((*d).into())).collect())
        }
        ParameterValue::IntegerArray(v) => {
            Value::Sequence(v.iter().map(|d| Value::Number((*d).into())).collect())
        }
        ParameterValue::BooleanArray(v) => {
            Value::Sequence(v.iter().map(|d| Value::Bool(*d)).collect())
        }
        ParameterValue::StringArray(v) => {
            Value::Sequence(v.iter().map(|d| Value::String(d.clone())).collect())
        }
        ParameterValue::ByteArray(v) => {
            Value::Sequence(v.iter().map(|d| Value::Number((*d).into())).collect())
        }
    }
}

/// Loads a node's parameters: defaults, then params files, then `-p` overrides.
pub fn load<P: NodeParams>(
    files: &[std::path::PathBuf],
    overrides: &[(String, String)],
    fq_node: &str,
    node: &str,
) -> Result<(P, Flat), ParamError> {
    let mut flat = defaults::<P>();
    // `model_file`: the model from a file in params/model.yaml's keys, for every node that
    // has a `model` block (read at start-up; it replaces the whole block).
    let has_model = flat.contains_key("model.dt");
    let mut model_file: Option<(String, String)> = None;
    for path in files {
        let text = std::fs::read_to_string(path).map_err(|e| ParamError::File {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let origin = format!(" (in {})", path.display());
        for entry in params_file_entries(&text, path, fq_node, node)? {
            for (k, v) in entry {
                if k == "use_sim_time" {
                    continue; // ros2-client's own parameter
                }
                if k == "model_file" && has_model {
                    model_file = Some((value_text(&v), origin.clone()));
                    continue;
                }
                overlay(&mut flat, &k, v, &origin)?;
            }
        }
    }
    for (k, raw) in overrides {
        if k == "use_sim_time" {
            continue;
        }
        if k == "model_file" && has_model {
            model_file = Some((raw.clone(), " (from -p)".into()));
            continue;
        }
        let v: Value = yaml_serde::from_str(raw).unwrap_or(Value::String(raw.clone()));
        let mut leaves = Flat::new();
        flatten(k, &v, &mut leaves);
        for (lk, lv) in leaves {
            overlay(&mut flat, &lk, lv, " (from -p)")?;
        }
    }
    if let Some((path, origin)) = model_file.filter(|(p, _)| !p.is_empty()) {
        let bad = |message: String| ParamError::BadValue {
            key: "model_file".into(),
            origin: origin.clone(),
            message,
        };
        let text = std::fs::read_to_string(&path)
            .map_err(|e| bad(format!("{path:?}: cannot read it: {e}")))?;
        let model = pe_hybrid::model::ModelParams::from_yaml(&text)
            .map_err(|e| bad(format!("{path:?}: {e}")))?;
        let mut leaves = Flat::new();
        flatten(
            "model",
            &yaml_serde::to_value(model).expect("a model serializes"),
            &mut leaves,
        );
        if let Some((k, _)) = overrides.iter().find(|(k, _)| k.starts_with("model.")) {
            return Err(bad(format!(
                "{path:?} replaces the whole model, so `-p {k}` would be lost: put the value \
                 into the file, or leave model_file out"
            )));
        }
        // The file is a whole, validated model: its values replace the block as they are
        // (a `null` tendon stiffness included, whatever a params file said before).
        for (lk, lv) in leaves {
            if !flat.contains_key(&lk) {
                return Err(bad(format!("the node has no parameter `{lk}`")));
            }
            flat.insert(lk, lv);
        }
    }
    let p = build::<P>(&flat)?;
    Ok((p, flat))
}

/// A scalar parameter value as text (a path given in a params file).
fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Null => String::new(),
        other => yaml_serde::to_string(other)
            .unwrap_or_default()
            .trim()
            .to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Inner {
        kp: f64,
        name: String,
    }
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct P {
        rate: f64,
        lockstep: bool,
        pi: Inner,
    }
    impl Default for Inner {
        fn default() -> Self {
            Self {
                kp: 1.0,
                name: "x".into(),
            }
        }
    }
    impl Default for P {
        fn default() -> Self {
            Self {
                rate: 250.0,
                lockstep: false,
                pi: Inner::default(),
            }
        }
    }
    impl NodeParams for P {
        fn validate(&self) -> Result<(), String> {
            if self.rate > 0.0 {
                Ok(())
            } else {
                Err(format!("parameter `rate` = {} must be > 0", self.rate))
            }
        }
    }

    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct WithModel {
        rate: f64,
        model: pe_hybrid::model::ModelParams,
    }
    impl NodeParams for WithModel {
        fn validate(&self) -> Result<(), String> {
            Ok(())
        }
    }

    #[test]
    fn a_model_file_replaces_the_model_block() {
        let dir = tempfile::tempdir().unwrap();
        let arm = dir.path().join("arm.yaml");
        std::fs::write(&arm, include_str!("../../../params/arms/mismatched.yaml")).unwrap();
        let file = dir.path().join("p.yaml");
        std::fs::write(
            &file,
            format!(
                "/**:\n  ros__parameters:\n    model_file: {}\n",
                arm.display()
            ),
        )
        .unwrap();
        let (p, flat) = load::<WithModel>(&[file], &[], "/pe_arm/x", "x").unwrap();
        assert_eq!(p.model.arm.inertia, 0.9);
        assert_eq!(p.model.pam.tendon_stiffness, Some(4.0e5));
        assert_eq!(flat["model.arm.inertia"], Value::from(0.9));
        // A file that is not a model is refused, naming the parameter and the key.
        let bad = dir.path().join("bad.yaml");
        std::fs::write(&bad, "dt: 0.004\narm: {mass: -1}\n").unwrap();
        let err = load::<WithModel>(
            &[],
            &[("model_file".into(), bad.display().to_string())],
            "/pe_arm/x",
            "x",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("model_file") && err.contains("bad.yaml"),
            "{err}"
        );
        // `-p model.*` beside it would be lost: refused, naming both.
        let err = load::<WithModel>(
            &[],
            &[
                ("model_file".into(), arm.display().to_string()),
                ("model.arm.mass".into(), "5.0".into()),
            ],
            "/pe_arm/x",
            "x",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("model_file") && err.contains("model.arm.mass"),
            "{err}"
        );
        // A node without a model has no such parameter.
        let err = load::<P>(&[], &[("model_file".into(), "m.yaml".into())], "/x", "x")
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown parameter `model_file`"), "{err}");
    }

    #[test]
    fn files_wildcards_and_overrides() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    rate: 100.0\n    use_sim_time: true\nother:\n  ros__parameters:\n    rate: 1.0\n/pe_arm/plant:\n  ros__parameters:\n    pi:\n      kp: 3.5\n",
        )
        .unwrap();
        let (p, flat) = load::<P>(
            std::slice::from_ref(&f),
            &[("lockstep".into(), "true".into())],
            "/pe_arm/plant",
            "plant",
        )
        .unwrap();
        assert_eq!(
            p,
            P {
                rate: 100.0,
                lockstep: true,
                pi: Inner {
                    kp: 3.5,
                    name: "x".into()
                }
            }
        );
        assert_eq!(flat["pi.kp"], Value::from(3.5));
        // Unknown key, naming it and the file.
        std::fs::write(&f, "plant:\n  ros__parameters:\n    pi:\n      kq: 1.0\n").unwrap();
        let e = load::<P>(std::slice::from_ref(&f), &[], "/pe_arm/plant", "plant")
            .unwrap_err()
            .to_string();
        assert!(e.contains("pi.kq") && e.contains("p.yaml"), "{e}");
        // Out of range.
        let e = load::<P>(&[], &[("rate".into(), "-1".into())], "/n", "n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("rate") && e.contains("-1"), "{e}");
        // A wrong type names the field.
        let e = load::<P>(&[], &[("lockstep".into(), "maybe".into())], "/n", "n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("lockstep"), "{e}");
    }

    #[test]
    fn parameter_values_round_trip() {
        for v in [
            Value::from(1.5),
            Value::from(true),
            Value::from("s"),
            Value::from(3),
        ] {
            let p = to_parameter_value(&v).unwrap();
            assert_eq!(from_parameter_value(&p), v);
        }
    }
}
