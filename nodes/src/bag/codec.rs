//! The suite's message types as bag data: CDR bytes with the 4-byte encapsulation header
//! (`00 01 00 00`, little endian, as every ROS 2 middleware sends them) and each type's stamp.

use byteorder::{BigEndian, LittleEndian};
use pe_hybrid_msgs::{
    Clock, DiagnosticArray, HybridTrajectory, JointState, MotorCommand, PamState, PressureCommand,
    RosType, StringMsg, TFMessage, Time,
};
use serde::{de::DeserializeOwned, Serialize};

/// CDR little endian encapsulation.
pub const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// `m` as bag data.
pub fn encode<M: Serialize>(m: &M) -> Result<Vec<u8>, String> {
    let body = cdr_encoding::to_vec::<M, LittleEndian>(m).map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Bag data as `M` (classic CDR, either byte order).
pub fn decode<M: DeserializeOwned>(data: &[u8]) -> Result<M, String> {
    if data.len() < 4 {
        return Err(format!(
            "{} bytes: shorter than the CDR encapsulation header",
            data.len()
        ));
    }
    let r = match data[..2] {
        [0, 1] => cdr_encoding::from_bytes::<M, LittleEndian>(&data[4..]),
        [0, 0] => cdr_encoding::from_bytes::<M, BigEndian>(&data[4..]),
        [a, b] => return Err(format!("encapsulation {a:02x}{b:02x} is not classic CDR")),
        _ => unreachable!("two bytes"),
    };
    r.map(|(m, _)| m).map_err(|e| e.to_string())
}

/// A message whose stamp becomes the MCAP publish time.
pub trait Stamped {
    fn stamp(&self) -> Time;
}

macro_rules! stamped_by_header {
    ($($t:ty),*) => {$(
        impl Stamped for $t {
            fn stamp(&self) -> Time {
                self.header.stamp
            }
        }
    )*};
}
stamped_by_header!(
    JointState,
    PamState,
    PressureCommand,
    MotorCommand,
    HybridTrajectory,
    DiagnosticArray
);

/// A string has no stamp: its publish time is 0 (the bag's log time is its receive time).
impl Stamped for StringMsg {
    fn stamp(&self) -> Time {
        Time::ZERO
    }
}

/// A transform message: its first transform's stamp.
impl Stamped for TFMessage {
    fn stamp(&self) -> Time {
        self.transforms
            .first()
            .map_or(Time::ZERO, |t| t.header.stamp)
    }
}

impl Stamped for Clock {
    fn stamp(&self) -> Time {
        self.clock
    }
}

/// Nanoseconds of a stamp, 0 for one before the epoch.
pub fn stamp_ns<M: Stamped>(m: &M) -> u64 {
    m.stamp().to_nanos().max(0) as u64
}

/// `pkg/msg/Name` of a message type.
pub fn type_name<M: RosType>() -> String {
    format!("{}/msg/{}", M::PACKAGE, M::NAME)
}

/// Calls `$m!` with every message type the suite publishes (each also the name of its
/// [`Kind`]): the one list the recorder's subscriptions and the player's publishers are
/// generated from.
#[macro_export]
macro_rules! with_suite_types {
    ($m:ident) => {
        $m!(
            JointState,
            PamState,
            PressureCommand,
            MotorCommand,
            HybridTrajectory,
            DiagnosticArray,
            Clock,
            StringMsg,
            TFMessage
        );
    };
}

macro_rules! kinds {
    ($($t:ident),*) => {
        /// The types the suite publishes, by bag type name.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum Kind {
            $($t),*
        }

        impl Kind {
            pub const ALL: &'static [Kind] = &[$(Kind::$t),*];

            pub fn type_name(self) -> String {
                match self {
                    $(Kind::$t => type_name::<$t>()),*
                }
            }
        }
    };
}
with_suite_types!(kinds);

impl Kind {
    pub fn from_type_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.type_name() == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pe_hybrid_msgs::Header;

    #[test]
    fn encode_decode_round_trip_with_the_header_bytes() {
        let js = JointState {
            header: Header {
                stamp: Time::new(3, 5),
                frame_id: String::new(),
            },
            name: vec!["knee".into()],
            position: vec![0.25],
            velocity: vec![-1.0],
            effort: vec![2.0],
        };
        let bytes = encode(&js).unwrap();
        assert_eq!(bytes[..4], CDR_LE);
        assert_eq!(decode::<JointState>(&bytes).unwrap(), js);
        assert_eq!(stamp_ns(&js), 3_000_000_005);
        assert!(decode::<JointState>(&bytes[..3]).is_err());
        assert!(decode::<JointState>(&bytes[..bytes.len() - 4]).is_err());
        for &k in Kind::ALL {
            assert_eq!(Kind::from_type_name(&k.type_name()), Some(k));
            assert!(
                super::super::msgdefs::find(&k.type_name()).is_some(),
                "{k:?}"
            );
        }
    }
}
