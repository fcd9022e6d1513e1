//! What every node of the suite must agree on: the arm's model (with its sampling time) and
//! the motor's torque limit. Each node loads its own copy from its parameters; the plant
//! bridge announces its block, and the controllers and the planner compare theirs with it
//! (`pe_arm/suite`), so that a node started with another model file is found out at once and
//! named, instead of silently commanding a different arm.

use crate::model::ModelParams;
use crate::safety::SafetyConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One node's view of the suite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteBlock {
    pub model: ModelParams,
    /// The control rate [Hz]: 1 / `model.dt`.
    pub rate: f64,
    /// The motor's torque limit [N m], for the nodes that have one.
    pub motor_limit: Option<f64>,
    /// The safety layer's limits (the plant bridge's): the joint's range, which the planner
    /// keeps its tasks inside. Not compared between nodes.
    #[serde(default)]
    pub safety: Option<SafetyConfig>,
}

fn leaves(prefix: &str, v: &yaml_serde::Value, out: &mut BTreeMap<String, yaml_serde::Value>) {
    match v {
        yaml_serde::Value::Mapping(m) => {
            for (k, v) in m {
                let k = k.as_str().unwrap_or("?");
                let key = if prefix.is_empty() {
                    k.to_string()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(&key, v, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.clone());
        }
    }
}

fn same(a: &yaml_serde::Value, b: &yaml_serde::Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0),
        _ => a == b,
    }
}

impl SuiteBlock {
    /// A node's block: `rate` from the model's `dt`.
    pub fn new(model: &ModelParams, motor_limit: Option<f64>) -> Self {
        Self {
            model: *model,
            rate: 1.0 / model.dt,
            motor_limit,
            safety: None,
        }
    }

    /// The block with the safety layer's limits (the plant bridge's).
    pub fn with_safety(mut self, safety: SafetyConfig) -> Self {
        self.safety = Some(safety);
        self
    }

    /// Every key on which `self` (here) and `other` (there) differ, as `key = here (there:
    /// there)`; a motor limit only one of them has is not compared. Empty: they agree.
    pub fn differences(&self, other: &Self) -> Vec<String> {
        let flat = |b: &Self| {
            let mut m = BTreeMap::new();
            let mut v = yaml_serde::to_value(b).unwrap_or(yaml_serde::Value::Null);
            if let yaml_serde::Value::Mapping(map) = &mut v {
                if b.motor_limit.is_none()
                    || other.motor_limit.is_none()
                    || self.motor_limit.is_none()
                {
                    map.remove("motor_limit");
                }
                map.remove("safety");
            }
            leaves("", &v, &mut m);
            m
        };
        let (here, there) = (flat(self), flat(other));
        let show = |v: Option<&yaml_serde::Value>| {
            v.map_or("(none)".to_string(), |v| {
                yaml_serde::to_string(v)
                    .unwrap_or_default()
                    .trim()
                    .to_string()
            })
        };
        here.keys()
            .chain(there.keys().filter(|k| !here.contains_key(*k)))
            .filter(|k| match (here.get(*k), there.get(*k)) {
                (Some(a), Some(b)) => !same(a, b),
                _ => true,
            })
            .map(|k| {
                format!(
                    "{k} = {} (there: {})",
                    show(here.get(k)),
                    show(there.get(k))
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_name_each_key_and_agreement_is_empty() {
        let a = SuiteBlock::new(&ModelParams::default(), Some(300.0));
        assert!(a.differences(&a.clone()).is_empty());
        let mut m = ModelParams::default();
        m.arm.mass = 5.0;
        m.dt = 0.002;
        let b = SuiteBlock::new(&m, Some(100.0));
        let d = a.differences(&b);
        assert_eq!(d.len(), 4, "{d:?}");
        assert!(
            d.iter()
                .any(|s| s.starts_with("model.arm.mass = 4.2 (there: 5")),
            "{d:?}"
        );
        assert!(d.iter().any(|s| s.starts_with("rate = 250")), "{d:?}");
        assert!(
            d.iter().any(|s| s.starts_with("motor_limit = 300")),
            "{d:?}"
        );
        // A node without a motor limit compares the rest only.
        let c = SuiteBlock::new(&ModelParams::default(), None);
        assert!(a.differences(&c).is_empty());
        assert!(c.differences(&a).is_empty());
    }
}
