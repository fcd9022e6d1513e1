//! RIHS01 type description hashes (REP 2011), as `ros2 bag` stores them per topic: the SHA-256
//! of the JSON type description of a message and every type it references.

use super::msgdefs::{self, Field};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

fn primitive_id(element: &str) -> Option<u8> {
    Some(match element {
        "int8" => 2,
        "uint8" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "char" => 13,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// One field's JSON, and the nested type it names (if any).
fn field_json(f: &Field<'_>, owner: &str) -> Result<(String, Option<String>), String> {
    let (element, suffix) = match f.ty.find('[') {
        Some(i) => (&f.ty[..i], Some(f.ty[i + 1..].trim_end_matches(']'))),
        None => (f.ty, None),
    };
    let number = |s: &str| {
        s.parse::<u64>()
            .map_err(|_| format!("`{owner}` field `{}`: bad bound in `{}`", f.name, f.ty))
    };
    let (increment, capacity) = match suffix {
        None => (0, 0),
        Some("") => (144, 0),
        Some(b) if b.starts_with("<=") => (96, number(&b[2..])?),
        Some(n) => (48, number(n)?),
    };
    let (base, string_capacity) = match element.split_once("<=") {
        Some((b, n)) => (b, number(n)?),
        None => (element, 0),
    };
    let (id, nested) = if msgdefs::is_primitive(base) {
        let id = primitive_id(base).expect("listed primitive");
        let id = match (base, string_capacity) {
            ("string", n) if n > 0 => 21,
            ("wstring", n) if n > 0 => 22,
            _ => id,
        };
        (id, None)
    } else {
        (1, Some(msgdefs::resolve(base, owner)))
    };
    let json = format!(
        "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {capacity}, \"string_capacity\": {string_capacity}, \"nested_type_name\": \"{}\"}}}}",
        f.name,
        u64::from(id) + increment,
        nested.as_deref().unwrap_or("")
    );
    Ok((json, nested))
}

fn struct_json(name: &str, all: &mut BTreeMap<String, String>) -> Result<(), String> {
    if all.contains_key(name) {
        return Ok(());
    }
    let def = msgdefs::find(name).ok_or_else(|| format!("no message definition for `{name}`"))?;
    let mut fields = msgdefs::fields(def.text);
    if fields.is_empty() {
        fields.push(Field {
            ty: "uint8",
            name: "structure_needs_at_least_one_member",
        });
    }
    let mut parts = Vec::new();
    let mut nested = Vec::new();
    for f in &fields {
        let (json, n) = field_json(f, name)?;
        parts.push(json);
        nested.extend(n);
    }
    all.insert(
        name.to_string(),
        format!(
            "{{\"type_name\": \"{name}\", \"fields\": [{}]}}",
            parts.join(", ")
        ),
    );
    for n in nested {
        struct_json(&n, all)?;
    }
    Ok(())
}

/// The RIHS01 hash of `name` (`pkg/msg/Name`), e.g. `RIHS01_f49fb3ae...` for
/// `std_msgs/msg/Header`.
pub fn rihs01(name: &str) -> Result<String, String> {
    let mut all = BTreeMap::new();
    struct_json(name, &mut all)?;
    let main = all.remove(name).expect("inserted first");
    let referenced: Vec<&str> = all.values().map(String::as_str).collect();
    let json = format!(
        "{{\"type_description\": {main}, \"referenced_type_descriptions\": [{}]}}",
        referenced.join(", ")
    );
    let digest = Sha256::digest(json.as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    Ok(format!("RIHS01_{hex}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference values: the hashes ROS 2 Jazzy's generated type support carries, which the
    /// `rosbags` library's independent implementation (`Typestore.hash_rihs01`) reproduces.
    #[test]
    fn standard_types_hash_as_ros2_does() {
        for (name, expected) in [
            (
                "std_msgs/msg/Header",
                "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
            ),
            (
                "sensor_msgs/msg/JointState",
                "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
            ),
            (
                "builtin_interfaces/msg/Time",
                "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
            ),
            (
                "rosgraph_msgs/msg/Clock",
                "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
            ),
            (
                "diagnostic_msgs/msg/DiagnosticArray",
                "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
            ),
            (
                "diagnostic_msgs/msg/DiagnosticStatus",
                "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",
            ),
            (
                "diagnostic_msgs/msg/KeyValue",
                "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42",
            ),
        ] {
            assert_eq!(rihs01(name).unwrap(), expected, "{name}");
        }
    }

    #[test]
    fn every_known_type_has_a_hash() {
        for d in msgdefs::ALL {
            let h = rihs01(d.name).unwrap();
            assert_eq!(h.len(), "RIHS01_".len() + 64, "{}", d.name);
        }
    }
}
