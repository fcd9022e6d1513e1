//! lifecycle_msgs and std_srvs/Trigger: a CDR round trip per type, and the byte layout of a
//! few against ROS 2's CDR rules (an empty request is its one placeholder byte).

use byteorder::LittleEndian;
use pe_hybrid_msgs::lifecycle::*;
use pe_hybrid_msgs::{RosType, TriggerRequest, TriggerResponse};
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

fn roundtrip<T: Serialize + DeserializeOwned + PartialEq + Debug>(v: &T) -> Vec<u8> {
    let bytes = cdr_encoding::to_vec::<T, LittleEndian>(v).unwrap();
    let (back, used) = cdr_encoding::from_bytes::<T, LittleEndian>(&bytes).unwrap();
    assert_eq!(&back, v);
    assert_eq!(used, bytes.len());
    bytes
}

fn state(id: u8, label: &str) -> State {
    State {
        id,
        label: label.into(),
    }
}

fn transition(id: u8, label: &str) -> Transition {
    Transition {
        id,
        label: label.into(),
    }
}

fn description() -> TransitionDescription {
    TransitionDescription {
        transition: transition(Transition::TRANSITION_CONFIGURE, "configure"),
        start_state: state(State::PRIMARY_STATE_UNCONFIGURED, "unconfigured"),
        goal_state: state(State::TRANSITION_STATE_CONFIGURING, "configuring"),
    }
}

#[test]
fn every_type_round_trips() {
    roundtrip(&state(3, "active"));
    roundtrip(&transition(4, "deactivate"));
    roundtrip(&description());
    roundtrip(&TransitionEvent {
        timestamp: 1_700_000_000_123_456_789,
        transition: transition(40, "transition_success"),
        start_state: state(14, "deactivating"),
        goal_state: state(2, "inactive"),
    });
    roundtrip(&ChangeStateRequest {
        transition: transition(0, "activate"),
    });
    roundtrip(&ChangeStateResponse { success: true });
    roundtrip(&GetStateRequest::default());
    roundtrip(&GetStateResponse {
        current_state: state(2, "inactive"),
    });
    roundtrip(&GetAvailableStatesRequest::default());
    roundtrip(&GetAvailableStatesResponse {
        available_states: vec![state(0, "unknown"), state(1, "unconfigured")],
    });
    roundtrip(&GetAvailableTransitionsRequest::default());
    roundtrip(&GetAvailableTransitionsResponse {
        available_transitions: vec![description(), description()],
    });
    roundtrip(&TriggerRequest::default());
    roundtrip(&TriggerResponse {
        success: false,
        message: "fault still present: load cell".into(),
    });
}

#[test]
fn layout_follows_ros2_cdr() {
    // An empty request is rosidl's uint8 placeholder: one zero byte.
    for b in [
        roundtrip(&GetStateRequest::default()),
        roundtrip(&GetAvailableStatesRequest::default()),
        roundtrip(&GetAvailableTransitionsRequest::default()),
        roundtrip(&TriggerRequest::default()),
    ] {
        assert_eq!(b, [0]);
    }
    // State: uint8 id, pad to 4, string = u32 length incl. NUL, bytes, NUL.
    assert_eq!(
        roundtrip(&state(3, "active")),
        [3, 0, 0, 0, 7, 0, 0, 0, b'a', b'c', b't', b'i', b'v', b'e', 0]
    );
    // TransitionEvent: u64 timestamp, then the nested structs back to back, each aligned
    // only by its own members.
    let e = roundtrip(&TransitionEvent {
        timestamp: 5,
        transition: transition(1, "configure"),
        start_state: state(1, "unconfigured"),
        goal_state: state(10, "configuring"),
    });
    assert_eq!(&e[0..8], &5u64.to_le_bytes());
    assert_eq!(e[8], 1);
    assert_eq!(&e[12..16], &10u32.to_le_bytes());
    assert_eq!(&e[16..26], b"configure\0");
    assert_eq!(e[26], 1); // start_state.id right after the string, no padding for a u8
    assert_eq!(&e[28..32], &13u32.to_le_bytes());
    // Trigger response: bool, pad 3, string.
    let t = roundtrip(&TriggerResponse {
        success: true,
        message: "ok".into(),
    });
    assert_eq!(t, [1, 0, 0, 0, 3, 0, 0, 0, b'o', b'k', 0]);
}

#[test]
fn type_names_follow_ros2() {
    assert_eq!(
        TransitionEvent::type_name().dds_msg_type(),
        "lifecycle_msgs::msg::dds_::TransitionEvent_"
    );
    assert_eq!((State::PACKAGE, State::NAME), ("lifecycle_msgs", "State"));
    assert_eq!(
        (ChangeStateRequest::PACKAGE, ChangeStateRequest::NAME),
        ("lifecycle_msgs", "ChangeState_Request")
    );
    assert_eq!(
        (TriggerResponse::PACKAGE, TriggerResponse::NAME),
        ("std_srvs", "Trigger_Response")
    );
    let s = service_type("GetAvailableTransitions");
    assert_eq!(
        (s.package_name(), s.type_name()),
        ("lifecycle_msgs", "GetAvailableTransitions")
    );
    let t = pe_hybrid_msgs::trigger_service_type();
    assert_eq!((t.package_name(), t.type_name()), ("std_srvs", "Trigger"));
}
