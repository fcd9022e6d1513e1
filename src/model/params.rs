//! Typed model parameters with documented defaults (docs/model.md §2).
//!
//! Loaded from `params/model.yaml` (or any YAML with the same keys); unknown keys are an
//! error, and [`ModelParams::validate`] names the offending key and its allowed range.

use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// A parameter that failed validation or parsing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A value outside its allowed range; `key` is the dotted YAML path.
    #[error("parameter `{key}` = {value} is out of range: must be {allowed}")]
    OutOfRange {
        key: String,
        value: f64,
        allowed: &'static str,
    },
    /// Two values that must be ordered are not.
    #[error("parameters `{key}` are inconsistent: {reason}")]
    Inconsistent { key: String, reason: String },
    /// A name that is not one of the known ones.
    #[error("unknown {what} `{name}`; known: {known}")]
    Unknown {
        what: &'static str,
        name: String,
        known: String,
    },
    /// The YAML text could not be parsed into the typed structure.
    #[error("cannot parse {what}: {message}")]
    Parse { what: String, message: String },
}

/// Checks `lo <= value <= hi` (and finiteness), naming `key` on failure.
pub fn check_range(
    key: &str,
    value: f64,
    lo: f64,
    hi: f64,
    allowed: &'static str,
) -> Result<(), ParamError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ParamError::OutOfRange {
            key: key.to_string(),
            value,
            allowed,
        })
    }
}

/// Checks `value > 0` and finite.
pub fn check_positive(key: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError::OutOfRange {
            key: key.to_string(),
            value,
            allowed: "finite and > 0",
        })
    }
}

/// Checks `value >= 0` and finite.
pub fn check_non_negative(key: &str, value: f64) -> Result<(), ParamError> {
    check_range(key, value, 0.0, f64::INFINITY, "finite and >= 0")
}

/// The rigid arm (Table II).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmParams {
    /// Mass m [kg].
    pub mass: f64,
    /// Distance from the joint to the centre of mass l [m].
    pub length: f64,
    /// Viscous joint friction mu [N m s/rad].
    pub friction: f64,
    /// Moment of inertia about the joint I [kg m^2].
    pub inertia: f64,
    /// Gravitational acceleration g [m/s^2].
    pub gravity: f64,
}

impl Default for ArmParams {
    fn default() -> Self {
        Self {
            mass: 4.2,
            length: 0.4,
            friction: 0.169,
            inertia: 0.750,
            gravity: 9.81,
        }
    }
}

/// A quadratic fit `f(a) = a a^2 + b a + c` of PAM force [N] against contraction (Table I).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadFit {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

impl QuadFit {
    /// The force at contraction `alpha`.
    #[inline]
    pub fn eval(&self, alpha: f64) -> f64 {
        (self.a * alpha + self.b) * alpha + self.c
    }
    /// The derivative of the force with respect to contraction.
    #[inline]
    pub fn slope(&self, alpha: f64) -> f64 {
        2.0 * self.a * alpha + self.b
    }
}

/// The pneumatic artificial muscle and its wire (Sec. II-A, II-B).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PamParams {
    /// Lower fitted pressure P_l [MPa].
    pub p_lower: f64,
    /// Upper fitted pressure P_u [MPa].
    pub p_upper: f64,
    /// Force fit at P_l (a_l, b_l, c_l).
    pub fit_lower: QuadFit,
    /// Force fit at P_u (a_u, b_u, c_u).
    pub fit_upper: QuadFit,
    /// Pulley radius r [m] (assumed; not in the paper).
    pub pulley_radius: f64,
    /// PAM rest length l_pam [m] (assumed; not in the paper).
    pub rest_length: f64,
    /// Wire laxity sigma [m] (fitted by calibration).
    pub laxity: f64,
    /// Tendon spring k [N per unit contraction]; `null` (the default) = inextensible wire.
    pub tendon_stiffness: Option<f64>,
    /// Lowest contraction where the fits hold.
    pub alpha_min: f64,
    /// Highest contraction where the fits hold (FESTO data sheet: 0.25).
    pub alpha_max: f64,
    /// Lowest pressure the regulator can give [MPa].
    pub regulator_min: f64,
    /// Highest pressure the regulator can give [MPa].
    pub regulator_max: f64,
    /// How strong this muscle is against its fits: the force is `force_scale` times eq. (2)
    /// (identified; 1 = as fitted). A real muscle is not its data sheet.
    #[serde(default = "one")]
    pub force_scale: f64,
    /// The pressure the fits' zero is offset by [MPa]: eq. (2) is evaluated at
    /// `P - pressure_offset` (identified; 0 = none), e.g. a sensor's or regulator's offset.
    #[serde(default)]
    pub pressure_offset: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for PamParams {
    fn default() -> Self {
        Self {
            p_lower: 0.2,
            p_upper: 0.7,
            fit_lower: QuadFit {
                a: 22142.0,
                b: -13431.0,
                c: 2031.0,
            },
            fit_upper: QuadFit {
                a: 5426.0,
                b: -32110.0,
                c: 9839.0,
            },
            pulley_radius: 0.025,
            rest_length: 0.30,
            laxity: 0.0,
            tendon_stiffness: None,
            alpha_min: 0.0,
            alpha_max: 0.25,
            regulator_min: 0.0,
            regulator_max: 0.6,
            force_scale: 1.0,
            pressure_offset: 0.0,
        }
    }
}

/// How the valve lag factor beta is computed from eq. (10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ValveDiscretization {
    /// `beta = 1 - exp(-dt/C)`: the exact discretization of a first-order lag (docs/model.md §4).
    #[default]
    Exact,
    /// `beta = 1 - exp(+dt/C)`: the paper's printed B_state (a typo; beta < 0).
    PaperPrint,
}

/// The valve (Sec. II-C).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveParams {
    /// Time constant C [s].
    pub time_constant: f64,
    /// Which reading of eq. (10) to use.
    #[serde(default)]
    pub discretization: ValveDiscretization,
}

impl Default for ValveParams {
    fn default() -> Self {
        Self {
            time_constant: 0.4,
            discretization: ValveDiscretization::Exact,
        }
    }
}

/// The PAM torque limit of eq. (11) (Fig. 6 conditions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitParams {
    /// tau_p_max [N m]: how much the limit falls from theta = 0 to theta_max.
    pub tau_p_max: f64,
    /// tau_p_base [N m]: the limit at theta_max.
    pub tau_p_base: f64,
    /// theta_max [rad]: the end of the PAM's movable range.
    pub theta_max: f64,
}

impl Default for LimitParams {
    fn default() -> Self {
        Self {
            tau_p_max: 50.0,
            tau_p_base: 20.0,
            theta_max: FRAC_PI_2,
        }
    }
}

/// Sign of the gravity term in the velocity row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GravitySign {
    /// `-m g l sin(theta)`: restoring, theta = 0 hanging (docs/model.md §1).
    #[default]
    Restoring,
    /// `+m g l sin(theta)`: as the paper prints H_extra.
    PaperPrint,
}

/// Which PAM torque the velocity row of eq. (12) sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PamTorqueTiming {
    /// The torque after this sample's valve update, `tau_p + beta u1` (B_state's entry).
    #[default]
    AfterValveUpdate,
    /// The torque before it, `tau_p`.
    BeforeValveUpdate,
}

/// The readings docs/model.md fixes where the paper is ambiguous; each can be switched back.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Conventions {
    #[serde(default)]
    pub gravity: GravitySign,
    #[serde(default)]
    pub pam_torque_timing: PamTorqueTiming,
}

/// Every parameter of the arm model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelParams {
    /// Sampling time dt [s] (Table II: 0.004 s, 250 Hz).
    pub dt: f64,
    pub arm: ArmParams,
    pub pam: PamParams,
    pub valve: ValveParams,
    pub limits: LimitParams,
    #[serde(default)]
    pub conventions: Conventions,
}

impl Default for ModelParams {
    fn default() -> Self {
        Self {
            dt: 0.004,
            arm: ArmParams::default(),
            pam: PamParams::default(),
            valve: ValveParams::default(),
            limits: LimitParams::default(),
            conventions: Conventions::default(),
        }
    }
}

impl ModelParams {
    /// Parses YAML text and validates it.
    pub fn from_yaml(text: &str) -> Result<Self, ParamError> {
        let p: Self = yaml_serde::from_str(text).map_err(|e| ParamError::Parse {
            what: "model parameters".into(),
            message: e.to_string(),
        })?;
        p.validate()?;
        Ok(p)
    }

    /// Checks every value; the error names the key and its allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("dt", self.dt, 1e-5, 0.1, "in [1e-5, 0.1] s")?;
        let a = &self.arm;
        check_positive("arm.mass", a.mass)?;
        check_positive("arm.length", a.length)?;
        check_non_negative("arm.friction", a.friction)?;
        check_positive("arm.inertia", a.inertia)?;
        check_non_negative("arm.gravity", a.gravity)?;
        let p = &self.pam;
        check_non_negative("pam.p_lower", p.p_lower)?;
        check_positive("pam.p_upper", p.p_upper)?;
        if p.p_upper <= p.p_lower {
            return Err(ParamError::Inconsistent {
                key: "pam.p_lower, pam.p_upper".into(),
                reason: format!("p_lower {} must be below p_upper {}", p.p_lower, p.p_upper),
            });
        }
        for (key, fit) in [
            ("pam.fit_lower", p.fit_lower),
            ("pam.fit_upper", p.fit_upper),
        ] {
            for (k, v) in [("a", fit.a), ("b", fit.b), ("c", fit.c)] {
                if !v.is_finite() {
                    return Err(ParamError::OutOfRange {
                        key: format!("{key}.{k}"),
                        value: v,
                        allowed: "finite",
                    });
                }
            }
        }
        check_positive("pam.pulley_radius", p.pulley_radius)?;
        check_positive("pam.rest_length", p.rest_length)?;
        check_range("pam.laxity", p.laxity, -1.0, 1.0, "in [-1, 1] m")?;
        if let Some(k) = p.tendon_stiffness {
            check_positive("pam.tendon_stiffness", k)?;
        }
        check_range("pam.alpha_min", p.alpha_min, 0.0, 1.0, "in [0, 1]")?;
        check_range("pam.alpha_max", p.alpha_max, 0.0, 1.0, "in [0, 1]")?;
        if p.alpha_max <= p.alpha_min {
            return Err(ParamError::Inconsistent {
                key: "pam.alpha_min, pam.alpha_max".into(),
                reason: "alpha_min must be below alpha_max".into(),
            });
        }
        check_non_negative("pam.regulator_min", p.regulator_min)?;
        check_positive("pam.regulator_max", p.regulator_max)?;
        if p.regulator_max <= p.regulator_min {
            return Err(ParamError::Inconsistent {
                key: "pam.regulator_min, pam.regulator_max".into(),
                reason: "regulator_min must be below regulator_max".into(),
            });
        }
        check_range(
            "pam.force_scale",
            p.force_scale,
            0.05,
            20.0,
            "in [0.05, 20]",
        )?;
        check_range(
            "pam.pressure_offset",
            p.pressure_offset,
            -0.2,
            0.2,
            "in [-0.2, 0.2] MPa",
        )?;
        // The two fits must not cross inside the valid range, or eq. (6) divides by zero.
        let n = 64;
        for i in 0..=n {
            let alpha = p.alpha_min + (p.alpha_max - p.alpha_min) * i as f64 / n as f64;
            let gap = p.fit_upper.eval(alpha) - p.fit_lower.eval(alpha);
            if gap.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                return Err(ParamError::Inconsistent {
                    key: "pam.fit_lower, pam.fit_upper".into(),
                    reason: format!(
                        "f_upper - f_lower = {gap} at alpha = {alpha}: the fit at p_upper must \
                         give more force than the fit at p_lower everywhere in [alpha_min, alpha_max]"
                    ),
                });
            }
        }
        check_positive("valve.time_constant", self.valve.time_constant)?;
        let l = &self.limits;
        check_non_negative("limits.tau_p_max", l.tau_p_max)?;
        check_non_negative("limits.tau_p_base", l.tau_p_base)?;
        check_positive("limits.theta_max", l.theta_max)?;
        Ok(())
    }

    /// `m g l` [N m]: the largest gravity torque.
    pub fn mgl(&self) -> f64 {
        self.arm.mass * self.arm.gravity * self.arm.length
    }

    /// The sign the gravity term carries in the velocity row (-1 restoring, +1 as printed).
    pub fn gravity_sign(&self) -> f64 {
        match self.conventions.gravity {
            GravitySign::Restoring => -1.0,
            GravitySign::PaperPrint => 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_yaml_equals_defaults() {
        let text = include_str!("../../params/model.yaml");
        assert_eq!(
            ModelParams::from_yaml(text).unwrap(),
            ModelParams::default()
        );
    }

    #[test]
    fn unknown_key_is_rejected_by_name() {
        let text = include_str!("../../params/model.yaml").replace("mass:", "mas:");
        let err = ModelParams::from_yaml(&text).unwrap_err().to_string();
        assert!(err.contains("mas"), "{err}");
    }

    #[test]
    fn out_of_range_names_key() {
        let mut p = ModelParams::default();
        p.arm.inertia = -1.0;
        let err = p.validate().unwrap_err().to_string();
        assert!(err.contains("arm.inertia") && err.contains("-1"), "{err}");
        let mut p = ModelParams::default();
        p.pam.fit_upper.c = 0.0;
        assert!(matches!(p.validate(), Err(ParamError::Inconsistent { .. })));
        let p = ModelParams {
            dt: f64::NAN,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("dt"));
    }
}
