//! The message definitions of every type the suite records, in `.msg` form: the suite's own
//! from `msgs/msg/` (the interface package's source of truth) and the standard ones it uses.
//! From them come the complete `ros2msg` definitions a bag embeds (rosbag2's
//! `docs/message_definition_encoding.md`) and the RIHS01 type hashes ([`super::typehash`]).

use std::collections::BTreeSet;

/// `pkg/msg/Name` and its `.msg` text.
pub struct MsgDef {
    pub name: &'static str,
    pub text: &'static str,
}

const TIME: &str = "\
# Time, as builtin_interfaces defines it.
int32 sec
uint32 nanosec
";
const HEADER: &str = "\
# Standard metadata for higher-level stamped data types.
builtin_interfaces/Time stamp
string frame_id
";
const JOINT_STATE: &str = "\
# The state of a set of torque controlled joints.
std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
";
const CLOCK: &str = "\
# Simulated time, published on /clock.
builtin_interfaces/Time clock
";
const KEY_VALUE: &str = "\
string key
string value
";
const DIAGNOSTIC_STATUS: &str = "\
# The status of an individual component of the robot.
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3
byte level
string name
string message
string hardware_id
KeyValue[] values
";
const DIAGNOSTIC_ARRAY: &str = "\
# An array of component diagnostics.
std_msgs/Header header
DiagnosticStatus[] status
";

const LIFECYCLE_STATE: &str = "\
# A state of a managed node (lifecycle_msgs): primary states, then transition states.
uint8 PRIMARY_STATE_UNKNOWN = 0
uint8 PRIMARY_STATE_UNCONFIGURED = 1
uint8 PRIMARY_STATE_INACTIVE = 2
uint8 PRIMARY_STATE_ACTIVE = 3
uint8 PRIMARY_STATE_FINALIZED = 4
uint8 TRANSITION_STATE_CONFIGURING = 10
uint8 TRANSITION_STATE_CLEANINGUP = 11
uint8 TRANSITION_STATE_SHUTTINGDOWN = 12
uint8 TRANSITION_STATE_ACTIVATING = 13
uint8 TRANSITION_STATE_DEACTIVATING = 14
uint8 TRANSITION_STATE_ERRORPROCESSING = 15
uint8 id
string label
";
const LIFECYCLE_TRANSITION: &str = "\
# A transition of a managed node (lifecycle_msgs): public ones, result ones, callback codes.
uint8 TRANSITION_CREATE = 0
uint8 TRANSITION_CONFIGURE = 1
uint8 TRANSITION_CLEANUP = 2
uint8 TRANSITION_ACTIVATE = 3
uint8 TRANSITION_DEACTIVATE = 4
uint8 TRANSITION_UNCONFIGURED_SHUTDOWN  = 5
uint8 TRANSITION_INACTIVE_SHUTDOWN = 6
uint8 TRANSITION_ACTIVE_SHUTDOWN = 7
uint8 TRANSITION_DESTROY = 8
uint8 TRANSITION_ON_CONFIGURE_SUCCESS = 10
uint8 TRANSITION_ON_CONFIGURE_FAILURE = 11
uint8 TRANSITION_ON_CONFIGURE_ERROR = 12
uint8 TRANSITION_ON_CLEANUP_SUCCESS = 20
uint8 TRANSITION_ON_CLEANUP_FAILURE = 21
uint8 TRANSITION_ON_CLEANUP_ERROR = 22
uint8 TRANSITION_ON_ACTIVATE_SUCCESS = 30
uint8 TRANSITION_ON_ACTIVATE_FAILURE = 31
uint8 TRANSITION_ON_ACTIVATE_ERROR = 32
uint8 TRANSITION_ON_DEACTIVATE_SUCCESS = 40
uint8 TRANSITION_ON_DEACTIVATE_FAILURE = 41
uint8 TRANSITION_ON_DEACTIVATE_ERROR = 42
uint8 TRANSITION_ON_SHUTDOWN_SUCCESS = 50
uint8 TRANSITION_ON_SHUTDOWN_FAILURE = 51
uint8 TRANSITION_ON_SHUTDOWN_ERROR = 52
uint8 TRANSITION_ON_ERROR_SUCCESS = 60
uint8 TRANSITION_ON_ERROR_FAILURE = 61
uint8 TRANSITION_ON_ERROR_ERROR = 62
uint8 TRANSITION_CALLBACK_SUCCESS = 97
uint8 TRANSITION_CALLBACK_FAILURE = 98
uint8 TRANSITION_CALLBACK_ERROR = 99
uint8 id
string label
";
const TRANSITION_DESCRIPTION: &str = "\
# A transition with its start and goal states.
Transition transition
State start_state
State goal_state
";
const TRANSITION_EVENT: &str = "\
# A managed node's transition, as published on its ~/transition_event.
uint64 timestamp
Transition transition
State start_state
State goal_state
";

const STRING: &str = "\
# A string (std_msgs): the suite announces its block on `suite` as YAML text.
string data
";

const VECTOR3: &str = "\
float64 x
float64 y
float64 z
";

const QUATERNION: &str = "\
float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

const TRANSFORM: &str = "\
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
";

const TRANSFORM_STAMPED: &str = "\
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
";

const TF_MESSAGE: &str = "\
geometry_msgs/TransformStamped[] transforms
";

/// Every definition known here.
pub const ALL: &[MsgDef] = &[
    MsgDef {
        name: "geometry_msgs/msg/Vector3",
        text: VECTOR3,
    },
    MsgDef {
        name: "geometry_msgs/msg/Quaternion",
        text: QUATERNION,
    },
    MsgDef {
        name: "geometry_msgs/msg/Transform",
        text: TRANSFORM,
    },
    MsgDef {
        name: "geometry_msgs/msg/TransformStamped",
        text: TRANSFORM_STAMPED,
    },
    MsgDef {
        name: "tf2_msgs/msg/TFMessage",
        text: TF_MESSAGE,
    },
    MsgDef {
        name: "builtin_interfaces/msg/Time",
        text: TIME,
    },
    MsgDef {
        name: "std_msgs/msg/Header",
        text: HEADER,
    },
    MsgDef {
        name: "sensor_msgs/msg/JointState",
        text: JOINT_STATE,
    },
    MsgDef {
        name: "std_msgs/msg/String",
        text: STRING,
    },
    MsgDef {
        name: "rosgraph_msgs/msg/Clock",
        text: CLOCK,
    },
    MsgDef {
        name: "diagnostic_msgs/msg/KeyValue",
        text: KEY_VALUE,
    },
    MsgDef {
        name: "diagnostic_msgs/msg/DiagnosticStatus",
        text: DIAGNOSTIC_STATUS,
    },
    MsgDef {
        name: "diagnostic_msgs/msg/DiagnosticArray",
        text: DIAGNOSTIC_ARRAY,
    },
    MsgDef {
        name: "lifecycle_msgs/msg/State",
        text: LIFECYCLE_STATE,
    },
    MsgDef {
        name: "lifecycle_msgs/msg/Transition",
        text: LIFECYCLE_TRANSITION,
    },
    MsgDef {
        name: "lifecycle_msgs/msg/TransitionDescription",
        text: TRANSITION_DESCRIPTION,
    },
    MsgDef {
        name: "lifecycle_msgs/msg/TransitionEvent",
        text: TRANSITION_EVENT,
    },
    MsgDef {
        name: "pe_hybrid_msgs/msg/HybridTrajectory",
        text: include_str!("../../../msgs/msg/HybridTrajectory.msg"),
    },
    MsgDef {
        name: "pe_hybrid_msgs/msg/PamState",
        text: include_str!("../../../msgs/msg/PamState.msg"),
    },
    MsgDef {
        name: "pe_hybrid_msgs/msg/PressureCommand",
        text: include_str!("../../../msgs/msg/PressureCommand.msg"),
    },
    MsgDef {
        name: "pe_hybrid_msgs/msg/MotorCommand",
        text: include_str!("../../../msgs/msg/MotorCommand.msg"),
    },
];

/// The definition of `name` (`pkg/msg/Name`).
pub fn find(name: &str) -> Option<&'static MsgDef> {
    ALL.iter().find(|d| d.name == name)
}

/// A field of a `.msg`: its name and type as written (`float64[]`, `std_msgs/Header`, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct Field<'a> {
    pub ty: &'a str,
    pub name: &'a str,
}

/// The fields of a `.msg` text, in order; comments, blank lines and constants are skipped.
pub fn fields(text: &str) -> Vec<Field<'_>> {
    text.lines()
        .filter_map(|line| {
            let line = line.split('#').next().unwrap_or("").trim();
            let mut words = line.split_whitespace();
            let (ty, name) = (words.next()?, words.next()?);
            // `TYPE NAME=value` or `TYPE NAME =value` is a constant.
            let rest: String = words.collect::<Vec<_>>().join(" ");
            if name.contains('=') || rest.starts_with('=') {
                return None;
            }
            Some(Field { ty, name })
        })
        .collect()
}

/// The type of a field with its array suffix removed: `float64[]` -> `float64`.
pub fn element_type(ty: &str) -> &str {
    ty.split('[').next().unwrap_or(ty)
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// Whether `element` (no array suffix, string bounds allowed) is a primitive type.
pub fn is_primitive(element: &str) -> bool {
    PRIMITIVES.contains(&element.split("<=").next().unwrap_or(element))
}

/// The full name `pkg/msg/Name` of a nested field type written in `owner`'s `.msg`.
pub fn resolve(element: &str, owner: &str) -> String {
    let package = owner.split('/').next().unwrap_or("");
    match element.split('/').collect::<Vec<_>>()[..] {
        [name] => format!("{package}/msg/{name}"),
        [pkg, name] => format!("{pkg}/msg/{name}"),
        _ => element.to_string(),
    }
}

/// The nested types `name` depends on, depth first in order of first use.
pub fn dependencies(name: &str) -> Result<Vec<&'static MsgDef>, String> {
    fn visit(
        name: &str,
        seen: &mut BTreeSet<String>,
        out: &mut Vec<&'static MsgDef>,
    ) -> Result<(), String> {
        let def = find(name).ok_or_else(|| format!("no message definition for `{name}`"))?;
        for f in fields(def.text) {
            let element = element_type(f.ty);
            if is_primitive(element) {
                continue;
            }
            let nested = resolve(element, name);
            if seen.insert(nested.clone()) {
                let d = find(&nested)
                    .ok_or_else(|| format!("`{name}` uses `{nested}`, which is not known"))?;
                out.push(d);
                visit(&nested, seen, out)?;
            }
        }
        Ok(())
    }
    let mut seen = BTreeSet::from([name.to_string()]);
    let mut out = Vec::new();
    visit(name, &mut seen, &mut out)?;
    Ok(out)
}

/// The complete `ros2msg` definition of `name`: its own `.msg`, then each nested type's after
/// a line of 80 `=` and `MSG: pkg/msg/Name`.
pub fn complete_definition(name: &str) -> Result<String, String> {
    let def = find(name).ok_or_else(|| format!("no message definition for `{name}`"))?;
    let mut out = def.text.trim_end().to_string();
    for d in dependencies(name)? {
        out.push('\n');
        out.push_str(&"=".repeat(80));
        out.push_str("\nMSG: ");
        out.push_str(d.name);
        out.push('\n');
        out.push_str(d.text.trim_end());
    }
    out.push('\n');
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_and_comments_are_not_fields() {
        let f = fields(DIAGNOSTIC_STATUS);
        let names: Vec<_> = f.iter().map(|f| f.name).collect();
        assert_eq!(names, ["level", "name", "message", "hardware_id", "values"]);
        let m = fields(include_str!("../../../msgs/msg/MotorCommand.msg"));
        assert_eq!(
            m[0],
            Field {
                ty: "std_msgs/Header",
                name: "header"
            }
        );
        assert!(m.iter().all(|f| !f.name.starts_with("MODE")));
    }

    #[test]
    fn every_known_type_resolves_completely() {
        for d in ALL {
            let text = complete_definition(d.name).unwrap();
            for dep in dependencies(d.name).unwrap() {
                assert!(
                    text.contains(&format!("\nMSG: {}\n", dep.name)),
                    "{}",
                    d.name
                );
            }
        }
        let js = complete_definition("sensor_msgs/msg/JointState").unwrap();
        let sections: Vec<_> = js.split(&"=".repeat(80)).collect();
        assert_eq!(sections.len(), 3);
        assert!(sections[1].starts_with("\nMSG: std_msgs/msg/Header\n"));
        assert!(sections[2].starts_with("\nMSG: builtin_interfaces/msg/Time\n"));
    }

    #[test]
    fn unknown_types_are_named() {
        assert!(complete_definition("foo_msgs/msg/Bar")
            .unwrap_err()
            .contains("foo_msgs/msg/Bar"));
    }

    /// Reference values from the `rosbags` library's ROS 2 Jazzy type store
    /// (`get_typestore(Stores.ROS2_JAZZY).hash_rihs01(name)`).
    #[test]
    fn standard_types_hash_as_ros2_does() {
        for (name, expected) in [
            (
                "std_msgs/msg/String",
                "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
            ),
            (
                "lifecycle_msgs/msg/State",
                "RIHS01_dd2d02b82f3ebc858e53c431b1e6e91f3ffc71436fc81d0715214ac6ee2107a0",
            ),
            (
                "lifecycle_msgs/msg/Transition",
                "RIHS01_c65d7b31ea134cba4f54fc867b817979be799f7452035cd35fac9b7421fb3424",
            ),
            (
                "lifecycle_msgs/msg/TransitionDescription",
                "RIHS01_c5f1cd4bb1ad2ba0e3329d4ac7015c52a674a72c1faf7974c37a33f4f6048b28",
            ),
            (
                "lifecycle_msgs/msg/TransitionEvent",
                "RIHS01_d5f8873a2f0146498f812d7885c7327ce27e463d36811d8792f35ee38c0d6c38",
            ),
            (
                "tf2_msgs/msg/TFMessage",
                "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
            ),
            (
                "geometry_msgs/msg/TransformStamped",
                "RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206",
            ),
        ] {
            assert_eq!(
                super::super::typehash::rihs01(name).unwrap(),
                expected,
                "{name}"
            );
        }
        let f = fields(LIFECYCLE_TRANSITION);
        assert_eq!(f.len(), 2, "constants are not fields: {f:?}");
    }
}
