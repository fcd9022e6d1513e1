"""ROS 2 wire types of lifecycle_msgs (Jazzy) and std_srvs/Trigger for the Cyclone DDS Python
binding (cyclonedds 11), in the style of ros2_types.py: field for field, final structs (XCDR1),
the DDS type names ROS 2 RMWs register.

Service payloads come in two framings, built by service_types(srv, cyclone):
  cyclone=True   rmw_cyclonedds_cpp: a {uint64 client_guid; int64 seq} header before the
                 ROS fields (see ros2_types.PlanTrajectoryRequest);
  cyclone=False  rmw_fastrtps_cpp (ros2-client's "Enhanced"): the ROS fields only; the
                 request id travels outside the payload.
A request with no fields has rosidl's one member `uint8 structure_needs_at_least_one_member`.

Importing this module starts no DDS traffic.
"""
import types
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import int64, sequence, uint8, uint64


@final
@dataclass
class State(IdlStruct, typename="lifecycle_msgs::msg::dds_::State_"):
    id: uint8 = 0
    label: str = ""


@final
@dataclass
class Transition(IdlStruct, typename="lifecycle_msgs::msg::dds_::Transition_"):
    id: uint8 = 0
    label: str = ""


@final
@dataclass
class TransitionDescription(IdlStruct, typename="lifecycle_msgs::msg::dds_::TransitionDescription_"):
    transition: Transition = field(default_factory=Transition)
    start_state: State = field(default_factory=State)
    goal_state: State = field(default_factory=State)


@final
@dataclass
class TransitionEvent(IdlStruct, typename="lifecycle_msgs::msg::dds_::TransitionEvent_"):
    timestamp: uint64 = 0
    transition: Transition = field(default_factory=Transition)
    start_state: State = field(default_factory=State)
    goal_state: State = field(default_factory=State)


class _New:
    """A default made afresh for each instance (a dataclass default_factory)."""

    def __init__(self, factory):
        self.factory = factory


_EMPTY = [("structure_needs_at_least_one_member", uint8, 0)]

# service name on the node -> (package, service type, request fields, response fields)
SERVICES = {
    "change_state": ("lifecycle_msgs", "ChangeState",
                     [("transition", Transition, _New(Transition))],
                     [("success", bool, False)]),
    "get_state": ("lifecycle_msgs", "GetState", _EMPTY,
                  [("current_state", State, _New(State))]),
    "get_available_states": ("lifecycle_msgs", "GetAvailableStates", _EMPTY,
                             [("available_states", sequence[State], _New(list))]),
    "get_available_transitions": ("lifecycle_msgs", "GetAvailableTransitions", _EMPTY,
                                  [("available_transitions", sequence[TransitionDescription], _New(list))]),
    "get_transition_graph": ("lifecycle_msgs", "GetAvailableTransitions", _EMPTY,
                             [("available_transitions", sequence[TransitionDescription], _New(list))]),
    "clear_fault": ("std_srvs", "Trigger", _EMPTY, [("success", bool, False), ("message", str, "")]),
}

_HEADER = [("client_guid", uint64, 0), ("seq", int64, 0)]
_made = {}


def _struct(name, typename, fields):
    def body(ns):
        ns["__annotations__"] = {n: t for n, t, _ in fields}
        for n, _, default in fields:
            ns[n] = field(default_factory=default.factory) if isinstance(default, _New) else default
    return final(dataclass(types.new_class(name, (IdlStruct,), {"typename": typename}, body)))


def service_types(srv, cyclone):
    """(Request, Response) classes of the node's service `srv` in the given framing."""
    pkg, name, req, resp = SERVICES[srv]
    key = (name, cyclone)
    if key not in _made:
        head = _HEADER if cyclone else []
        _made[key] = tuple(
            _struct(f"{name}_{part}{'_cyclone' if cyclone else ''}",
                    f"{pkg}::srv::dds_::{name}_{part}_", head + fields)
            for part, fields in (("Request", req), ("Response", resp)))
    return _made[key]
