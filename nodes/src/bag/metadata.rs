//! `metadata.yaml` of a rosbag2 bag, version 9 (what `ros2 bag` writes from Kilted on and
//! `rosbags` reads): per topic its type, serialization format, offered QoS profiles and type
//! hash; per file its time span and message count.

use serde::{Deserialize, Serialize};

/// The version this writer produces.
pub const VERSION: u32 = 9;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetadataFile {
    pub rosbag2_bagfile_information: BagMetadata,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Nanoseconds {
    pub nanoseconds: u64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SinceEpoch {
    pub nanoseconds_since_epoch: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BagMetadata {
    pub version: u32,
    pub storage_identifier: String,
    pub duration: Nanoseconds,
    pub starting_time: SinceEpoch,
    pub message_count: u64,
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub compression_format: String,
    #[serde(default)]
    pub compression_mode: String,
    #[serde(default)]
    pub relative_file_paths: Vec<String>,
    #[serde(default)]
    pub files: Vec<FileMetadata>,
    #[serde(default)]
    pub custom_data: Option<yaml_serde::Mapping>,
    #[serde(default)]
    pub ros_distro: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    pub message_count: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    /// Version 9: a list of profiles; version 8 and older: the same list as one YAML string.
    #[serde(default)]
    pub offered_qos_profiles: yaml_serde::Value,
    #[serde(default)]
    pub type_description_hash: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileMetadata {
    pub path: String,
    pub starting_time: SinceEpoch,
    pub duration: Nanoseconds,
    pub message_count: u64,
}

impl MetadataFile {
    pub fn to_yaml(&self) -> String {
        yaml_serde::to_string(self).expect("plain data serializes")
    }

    pub fn from_yaml(text: &str) -> Result<Self, String> {
        yaml_serde::from_str(text).map_err(|e| e.to_string())
    }
}

/// A QoS profile as `ros2 bag` records what a publisher offered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OfferedQos {
    pub reliable: bool,
    pub transient_local: bool,
    pub depth: u32,
}

/// rmw's infinite duration, as rosbag2 writes it.
const INFINITE: (u64, u64) = (9_223_372_036, 854_775_807);

impl OfferedQos {
    /// The profile as a version 9 YAML mapping.
    pub fn to_yaml(&self) -> yaml_serde::Value {
        let duration = |(sec, nsec): (u64, u64)| {
            let mut m = yaml_serde::Mapping::new();
            m.insert("sec".into(), sec.into());
            m.insert("nsec".into(), nsec.into());
            yaml_serde::Value::Mapping(m)
        };
        let mut m = yaml_serde::Mapping::new();
        m.insert("history".into(), "keep_last".into());
        m.insert("depth".into(), u64::from(self.depth).into());
        m.insert(
            "reliability".into(),
            if self.reliable {
                "reliable"
            } else {
                "best_effort"
            }
            .into(),
        );
        m.insert(
            "durability".into(),
            if self.transient_local {
                "transient_local"
            } else {
                "volatile"
            }
            .into(),
        );
        m.insert("deadline".into(), duration(INFINITE));
        m.insert("lifespan".into(), duration(INFINITE));
        m.insert("liveliness".into(), "automatic".into());
        m.insert("liveliness_lease_duration".into(), duration(INFINITE));
        m.insert("avoid_ros_namespace_conventions".into(), false.into());
        yaml_serde::Value::Mapping(m)
    }

    /// Reads a profile written by [`Self::to_yaml`] or by rosbag2 (version 9 names, or the
    /// numeric enums of version 8); `None` if it is not a mapping.
    pub fn from_yaml(v: &yaml_serde::Value) -> Option<Self> {
        let m = v.as_mapping()?;
        let word = |k: &str| {
            m.get(k).map(|v| match v {
                yaml_serde::Value::Number(n) => n.to_string(),
                other => other.as_str().unwrap_or("").to_string(),
            })
        };
        Some(Self {
            reliable: !matches!(word("reliability").as_deref(), Some("best_effort" | "2")),
            transient_local: matches!(word("durability").as_deref(), Some("transient_local" | "1")),
            depth: m.get("depth").and_then(|d| d.as_u64()).unwrap_or(0) as u32,
        })
    }

    /// The profiles of a topic's `offered_qos_profiles` (list, or YAML text of a list).
    pub fn list_from_yaml(v: &yaml_serde::Value) -> Vec<Self> {
        let parsed;
        let list = match v {
            yaml_serde::Value::String(s) => {
                parsed = yaml_serde::from_str::<yaml_serde::Value>(s).unwrap_or_default();
                &parsed
            }
            other => other,
        };
        list.as_sequence()
            .map(|s| s.iter().filter_map(Self::from_yaml).collect())
            .unwrap_or_default()
    }

    /// A list of profiles as the YAML text rosbag2 puts in MCAP channel metadata and in the
    /// sqlite3 `topics` table.
    pub fn list_to_yaml_text(list: &[Self]) -> String {
        let v = yaml_serde::Value::Sequence(list.iter().map(Self::to_yaml).collect());
        yaml_serde::to_string(&v)
            .expect("plain data")
            .trim_end()
            .to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_round_trips_both_ways_of_writing_it() {
        let q = OfferedQos {
            reliable: true,
            transient_local: true,
            depth: 1,
        };
        let list = yaml_serde::Value::Sequence(vec![q.to_yaml()]);
        assert_eq!(OfferedQos::list_from_yaml(&list), [q]);
        let text = yaml_serde::Value::String(OfferedQos::list_to_yaml_text(&[q]));
        assert_eq!(OfferedQos::list_from_yaml(&text), [q]);
        let v8 = yaml_serde::Value::String(
            "- history: 3\n  depth: 0\n  reliability: 2\n  durability: 2\n".into(),
        );
        assert_eq!(
            OfferedQos::list_from_yaml(&v8),
            [OfferedQos {
                reliable: false,
                transient_local: false,
                depth: 0
            }]
        );
    }
}
