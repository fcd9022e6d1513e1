//! The arm's URDF parses with a URDF library (urdf-rs) and agrees with `params/model.yaml`:
//! the joint, its limits, and the link's mass, centre of mass and inertia.

use pe_hybrid::model::ModelParams;
use pe_hybrid::urdf::{arm_urdf, JointLimits, BASE_FRAME, LINK_FRAME};

fn shipped_model() -> ModelParams {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/params/model.yaml"))
        .expect("params/model.yaml");
    yaml_serde::from_str(&text).expect("params/model.yaml parses as the model")
}

#[test]
fn the_urdf_parses_and_agrees_with_the_model_file() {
    let model = shipped_model();
    let limits = JointLimits {
        joint: "knee".into(),
        lower: -1.6,
        upper: 4.0,
        velocity: 20.0,
        effort: 350.0,
    };
    let text = arm_urdf(&model, &limits).unwrap();
    let robot = urdf_rs::read_from_string(&text).expect("a URDF urdf-rs reads");
    assert_eq!(robot.joints.len(), 1);
    let j = &robot.joints[0];
    assert_eq!(j.name, "knee");
    assert!(matches!(j.joint_type, urdf_rs::JointType::Revolute));
    assert_eq!(
        (j.parent.link.as_str(), j.child.link.as_str()),
        (BASE_FRAME, LINK_FRAME)
    );
    assert_eq!(j.axis.xyz.0, [0.0, 1.0, 0.0]);
    assert_eq!((j.limit.lower, j.limit.upper), (-1.6, 4.0));
    assert_eq!((j.limit.velocity, j.limit.effort), (20.0, 350.0));
    assert_eq!(j.dynamics.as_ref().unwrap().damping, model.arm.friction);
    let link = robot.links.iter().find(|l| l.name == LINK_FRAME).unwrap();
    let inertial = &link.inertial;
    assert_eq!(inertial.mass.value, model.arm.mass);
    assert_eq!(inertial.origin.xyz.0, [0.0, 0.0, -model.arm.length]);
    // The inertia about the joint (the model's) from the one about the centre of mass.
    let about_joint = inertial.inertia.iyy + model.arm.mass * model.arm.length.powi(2);
    assert!(
        (about_joint - model.arm.inertia).abs() < 1e-12,
        "{about_joint}"
    );
}
