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

/// Every definition known here.
pub const ALL: &[MsgDef] = &[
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
}
