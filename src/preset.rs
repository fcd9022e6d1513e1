//! Named task presets (`params/presets/*.yaml`), docs/model.md §7.
//!
//! The shipped presets are compiled in, so `pe_plan` and the planner node work from any
//! directory; a user's own preset file with the same keys loads the same way.

use crate::cost::Weights;
use crate::ilqg::Settings;
use crate::model::params::{check_non_negative, check_positive, check_range, ParamError};
use crate::task::{TaskKind, TaskSpec};
use serde::{Deserialize, Serialize};

/// Which task a preset is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskType {
    Swing,
    SwingUp,
}

impl TaskType {
    /// The name used on the command line and in messages.
    pub fn name(&self) -> &'static str {
        match self {
            TaskType::Swing => "swing",
            TaskType::SwingUp => "swing_up",
        }
    }
}

/// The sinusoidal reference of the swing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwingReference {
    /// f [Hz].
    pub frequency: f64,
    /// Amplitude [rad].
    pub amplitude: f64,
    /// Offset [rad].
    pub offset: f64,
}

/// The swing-up's target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwingUpTarget {
    /// Target angle [rad].
    pub target_angle: f64,
    /// Target velocity [rad/s].
    #[serde(default)]
    pub target_velocity: f64,
}

/// A named preset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    pub name: String,
    pub task: TaskType,
    #[serde(default)]
    pub description: String,
    /// Default duration [s].
    pub duration: f64,
    /// Motor torque limit [N m].
    pub motor_limit: f64,
    pub weights: Weights,
    /// Swing defaults (required for `task: swing`).
    #[serde(default)]
    pub swing: Option<SwingReference>,
    /// Swing-up defaults (required for `task: swing_up`).
    #[serde(default)]
    pub swing_up: Option<SwingUpTarget>,
    /// Solver settings (defaults if absent).
    #[serde(default)]
    pub solver: Settings,
}

/// Per-request changes to a preset's defaults; `None` keeps the default.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Overrides {
    pub frequency: Option<f64>,
    pub amplitude: Option<f64>,
    pub offset: Option<f64>,
    pub duration: Option<f64>,
    pub target_angle: Option<f64>,
}

const BUILTIN: [(&str, &str); 3] = [
    (
        "paper-deg",
        include_str!("../params/presets/paper-deg.yaml"),
    ),
    (
        "paper-rad",
        include_str!("../params/presets/paper-rad.yaml"),
    ),
    (
        "paper-swing-up",
        include_str!("../params/presets/paper-swing-up.yaml"),
    ),
];

/// The longest duration a preset or request may ask for [s].
pub const MAX_DURATION: f64 = 600.0;

impl Preset {
    /// The names of the compiled-in presets.
    pub fn builtin_names() -> Vec<&'static str> {
        BUILTIN.iter().map(|(n, _)| *n).collect()
    }

    /// A compiled-in preset by name.
    pub fn builtin(name: &str) -> Result<Self, ParamError> {
        let (_, text) =
            BUILTIN
                .iter()
                .find(|(n, _)| *n == name)
                .ok_or_else(|| ParamError::Unknown {
                    what: "preset",
                    name: name.to_string(),
                    known: Self::builtin_names().join(", "),
                })?;
        Self::from_yaml(text)
    }

    /// The default preset of a task: `paper-deg` for the swing, `paper-swing-up` for the swing-up.
    pub fn default_for(task: TaskType) -> Self {
        let name = match task {
            TaskType::Swing => "paper-deg",
            TaskType::SwingUp => "paper-swing-up",
        };
        Self::builtin(name).expect("shipped presets are valid (checked by tests)")
    }

    /// Parses and validates preset YAML.
    pub fn from_yaml(text: &str) -> Result<Self, ParamError> {
        let p: Self = yaml_serde::from_str(text).map_err(|e| ParamError::Parse {
            what: "preset".into(),
            message: e.to_string(),
        })?;
        p.validate()?;
        Ok(p)
    }

    /// Checks every value, naming the key.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range(
            "duration",
            self.duration,
            1e-9,
            MAX_DURATION,
            "in (0, 600] s",
        )?;
        check_non_negative("motor_limit", self.motor_limit)?;
        let w = &self.weights;
        for (k, v) in [
            ("weights.w_p", w.w_p),
            ("weights.w_v", w.w_v),
            ("weights.w_pn", w.w_pn),
            ("weights.w_m", w.w_m),
            ("weights.w_d", w.w_d),
        ] {
            check_non_negative(k, v)?;
        }
        check_positive("weights.w_u", w.w_u)?;
        self.solver.validate().map_err(|e| ParamError::OutOfRange {
            key: format!("solver.{}", e.key),
            value: e.value,
            allowed: e.allowed,
        })?;
        match self.task {
            TaskType::Swing => {
                let s = self.swing.ok_or_else(|| ParamError::Inconsistent {
                    key: "swing".into(),
                    reason: "a swing preset needs a `swing:` section".into(),
                })?;
                validate_swing(&s)?;
            }
            TaskType::SwingUp => {
                let s = self.swing_up.ok_or_else(|| ParamError::Inconsistent {
                    key: "swing_up".into(),
                    reason: "a swing-up preset needs a `swing_up:` section".into(),
                })?;
                check_range(
                    "swing_up.target_angle",
                    s.target_angle,
                    -10.0,
                    10.0,
                    "in [-10, 10] rad",
                )?;
                check_range(
                    "swing_up.target_velocity",
                    s.target_velocity,
                    -100.0,
                    100.0,
                    "in [-100, 100] rad/s",
                )?;
            }
        }
        Ok(())
    }

    /// The task this preset describes, with `overrides` applied and validated.
    pub fn to_spec(&self, overrides: &Overrides) -> Result<TaskSpec, ParamError> {
        let duration = overrides.duration.unwrap_or(self.duration);
        check_range("duration", duration, 1e-9, MAX_DURATION, "in (0, 600] s")?;
        let kind = match self.task {
            TaskType::Swing => {
                let d = self.swing.expect("validated");
                let s = SwingReference {
                    frequency: overrides.frequency.unwrap_or(d.frequency),
                    amplitude: overrides.amplitude.unwrap_or(d.amplitude),
                    offset: overrides.offset.unwrap_or(d.offset),
                };
                validate_swing(&s)?;
                TaskKind::Swing {
                    frequency: s.frequency,
                    amplitude: s.amplitude,
                    offset: s.offset,
                }
            }
            TaskType::SwingUp => {
                let d = self.swing_up.expect("validated");
                let angle = overrides.target_angle.unwrap_or(d.target_angle);
                check_range("target_angle", angle, -10.0, 10.0, "in [-10, 10] rad")?;
                TaskKind::SwingUp {
                    target_angle: angle,
                    target_velocity: d.target_velocity,
                }
            }
        };
        Ok(TaskSpec {
            kind,
            duration,
            weights: self.weights,
            motor_limit: self.motor_limit,
            initial_state: None,
            phases: None,
        })
    }
}

fn validate_swing(s: &SwingReference) -> Result<(), ParamError> {
    check_range("frequency", s.frequency, 0.0, 50.0, "in [0, 50] Hz")?;
    check_range("amplitude", s.amplitude, 0.0, 3.2, "in [0, 3.2] rad")?;
    check_range("offset", s.offset, -3.2, 3.2, "in [-3.2, 3.2] rad")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_presets_are_valid_and_as_model_md_says() {
        for name in Preset::builtin_names() {
            let p = Preset::builtin(name).unwrap();
            assert_eq!(p.name, name);
        }
        let deg = Preset::builtin("paper-deg").unwrap();
        let rad = Preset::builtin("paper-rad").unwrap();
        let factor = (180.0 / std::f64::consts::PI).powi(2);
        assert!((deg.weights.w_p - 1e5 * factor).abs() < 1e-3);
        assert_eq!(rad.weights.w_p, 1e5);
        for p in [&deg, &rad] {
            assert_eq!(
                (p.weights.w_v, p.weights.w_pn, p.weights.w_m, p.weights.w_u),
                (0.0, 1e-7, 200.0, 1e-6)
            );
            assert_eq!(p.duration, 10.0);
            assert_eq!(p.motor_limit, 300.0);
            assert_eq!(
                p.swing,
                Some(SwingReference {
                    frequency: 2.0,
                    amplitude: 0.25,
                    offset: 0.644
                })
            );
        }
        let up = Preset::builtin("paper-swing-up").unwrap();
        assert_eq!(up.task, TaskType::SwingUp);
        assert_eq!(
            (
                up.weights.w_p,
                up.weights.w_v,
                up.weights.w_pn,
                up.weights.w_m,
                up.weights.w_d
            ),
            (1e5, 1e3, 10.0, 300.0, 1e3)
        );
        assert_eq!((up.duration, up.motor_limit), (5.0, 10.0));
        assert_eq!(up.swing_up.unwrap().target_angle, std::f64::consts::PI);
    }

    #[test]
    fn bad_overrides_name_the_field() {
        let p = Preset::builtin("paper-deg").unwrap();
        let e = p
            .to_spec(&Overrides {
                frequency: Some(-1.0),
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("frequency"), "{e}");
        let e = p
            .to_spec(&Overrides {
                frequency: Some(f64::NAN),
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("frequency"), "{e}");
        let e = p
            .to_spec(&Overrides {
                duration: Some(0.0),
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("duration"), "{e}");
        let e = Preset::builtin("nope").unwrap_err();
        assert!(
            e.to_string().contains("nope") && e.to_string().contains("paper-deg"),
            "{e}"
        );
    }

    #[test]
    fn unknown_preset_key_is_rejected() {
        let text =
            include_str!("../params/presets/paper-deg.yaml").replace("motor_limit", "motor_limt");
        assert!(Preset::from_yaml(&text)
            .unwrap_err()
            .to_string()
            .contains("motor_limt"));
    }
}
