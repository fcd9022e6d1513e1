//! The robot description of the one-joint arm: a URDF with the `knee` joint, its limits, and
//! the link's mass, centre of mass and inertia from the model (docs/model.md §14), and the
//! joint's transform for `/tf`.
//!
//! Frames: `base_link` is fixed, `shank` turns about `base_link`'s y axis by theta; at
//! theta = 0 the link hangs along -z, so gravity (-z) pulls it back to 0.

use crate::model::ModelParams;

/// The joint's limits and names.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimits {
    pub joint: String,
    /// [rad]
    pub lower: f64,
    pub upper: f64,
    /// [rad/s]
    pub velocity: f64,
    /// |total torque| [N m]
    pub effort: f64,
}

/// The parent and child frames of the joint.
pub const BASE_FRAME: &str = "base_link";
pub const LINK_FRAME: &str = "shank";

/// The URDF of the arm. The link's inertia about its centre of mass is the model's inertia
/// about the joint less `m l^2` (parallel axes), about y; it must be positive.
pub fn arm_urdf(model: &ModelParams, limits: &JointLimits) -> Result<String, String> {
    let a = &model.arm;
    let i_com = a.inertia - a.mass * a.length * a.length;
    if i_com <= 0.0 {
        return Err(format!(
            "`model.arm.inertia` = {} is not above m l^2 = {}: no positive inertia about the centre of mass",
            a.inertia,
            a.mass * a.length * a.length
        ));
    }
    if !(limits.lower < limits.upper && limits.velocity > 0.0 && limits.effort > 0.0) {
        return Err(format!("bad joint limits: {limits:?}"));
    }
    // A thin rod from the joint to twice the centre of mass, for the eye only.
    let rod = 2.0 * a.length;
    // A rod: the same inertia about both transverse axes (x, and y, the joint's), a small
    // one about its own (z), so that the tensor is valid; the dynamics use only i_yy.
    let i_small = (i_com * 1e-3).max(1e-6);
    Ok(format!(
        r#"<?xml version="1.0"?>
<!-- The pe_hybrid arm (generated from the model: docs/model.md §14) -->
<robot name="pe_hybrid_arm">
  <link name="{BASE_FRAME}"/>
  <link name="{LINK_FRAME}">
    <inertial>
      <origin xyz="0 0 {com_z}" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="{i_com}" ixy="0" ixz="0" iyy="{i_com}" iyz="0" izz="{i_small}"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {rod_z}" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.02" length="{rod}"/>
      </geometry>
    </visual>
  </link>
  <joint name="{joint}" type="revolute">
    <parent link="{BASE_FRAME}"/>
    <child link="{LINK_FRAME}"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="{lower}" upper="{upper}" effort="{effort}" velocity="{velocity}"/>
    <dynamics damping="{damping}" friction="0"/>
  </joint>
</robot>
"#,
        com_z = -a.length,
        mass = a.mass,
        rod_z = -rod / 2.0,
        joint = limits.joint,
        lower = limits.lower,
        upper = limits.upper,
        effort = limits.effort,
        velocity = limits.velocity,
        damping = a.friction,
    ))
}

/// The rotation of `shank` in `base_link` at angle theta: about y, as a quaternion
/// `(x, y, z, w)`.
pub fn knee_rotation(theta: f64) -> [f64; 4] {
    let h = 0.5 * theta;
    [0.0, h.sin(), 0.0, h.cos()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_inertia_below_m_l_squared_is_refused_naming_it() {
        let mut m = ModelParams::default();
        m.arm.inertia = 0.5;
        let limits = JointLimits {
            joint: "knee".into(),
            lower: -1.0,
            upper: 1.0,
            velocity: 1.0,
            effort: 1.0,
        };
        assert!(arm_urdf(&m, &limits)
            .unwrap_err()
            .contains("model.arm.inertia"));
    }

    #[test]
    fn the_rotation_turns_the_hanging_link_about_y() {
        let [x, y, z, w] = knee_rotation(std::f64::consts::PI);
        assert!(x == 0.0 && z == 0.0 && (y - 1.0).abs() < 1e-12 && w.abs() < 1e-12);
    }
}
