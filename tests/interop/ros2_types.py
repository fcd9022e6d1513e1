"""ROS 2 wire types of the pe_hybrid suite for the Cyclone DDS Python binding (cyclonedds 11).

Each class mirrors one .msg/.srv field for field, in order. The DDS type name is the one
ROS 2 RMWs register: "<pkg>::msg::dds_::<Msg>_" and, for services,
"<pkg>::srv::dds_::<Srv>_Request_" / "_Response_". The structs are final, so they go on the
wire as classic CDR (XCDR1), which is what ROS 2 uses.

Importing this module starts no DDS traffic.
"""
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import float64, int32, int64, sequence, uint32, uint64

F64s = sequence[float64]  # ROS float64[]


def _f64s():
    return field(default_factory=list)


# --- builtin_interfaces, std_msgs, sensor_msgs -------------------------------------------

@final
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@final
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@final
@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: F64s = _f64s()
    velocity: F64s = _f64s()
    effort: F64s = _f64s()


# --- pe_hybrid_msgs/msg -------------------------------------------------------------------

@final
@dataclass
class PamState(IdlStruct, typename="pe_hybrid_msgs::msg::dds_::PamState_"):
    header: Header = field(default_factory=Header)
    pressure: float64 = 0.0
    pressure_command: float64 = 0.0
    force: float64 = 0.0
    torque: float64 = 0.0
    contraction: float64 = 0.0


@final
@dataclass
class HybridTrajectory(IdlStruct, typename="pe_hybrid_msgs::msg::dds_::HybridTrajectory_"):
    header: Header = field(default_factory=Header)
    plan_id: uint64 = 0
    dt: float64 = 0.0
    t: F64s = _f64s()
    theta: F64s = _f64s()
    theta_dot: F64s = _f64s()
    tau_pam: F64s = _f64s()
    u_pam: F64s = _f64s()
    tau_motor: F64s = _f64s()
    theta_ref: F64s = _f64s()
    theta_dot_ref: F64s = _f64s()
    feedback_gains: F64s = _f64s()  # 6 per step (2x3, row-major)
    tracking_start: uint32 = 0
    tracking_end: uint32 = 0
    gentle_motor_limit: float64 = 0.0
    hold_at_end: bool = False


# --- pe_hybrid_msgs/srv/PlanTrajectory, rmw_cyclonedds_cpp framing -------------------------
# rmw_cyclonedds_cpp puts a 16-byte header {uint64 guid; int64 seq} (native byte order) in
# front of the ROS request and response, right after the 4-byte encapsulation. XCDR1
# alignment counts from the payload start and 16 is a multiple of 8, so declaring the two
# fields first in the struct gives exactly those bytes. rmw_cyclonedds gives Cyclone no
# XTypes type information, so peers match on the type name alone; the name stays the ROS one.

@final
@dataclass
class PlanTrajectoryRequest(IdlStruct, typename="pe_hybrid_msgs::srv::dds_::PlanTrajectory_Request_"):
    client_guid: uint64 = 0  # the client's request-writer instance handle (rmw)
    seq: int64 = 0           # the client's request counter, from 1
    task: str = ""
    preset: str = ""
    frequency: float64 = 0.0
    amplitude: float64 = 0.0
    offset: float64 = 0.0
    duration: float64 = 0.0
    target_angle: float64 = 0.0
    execute: bool = False
    mpc: bool = False


@final
@dataclass
class PlanTrajectoryResponse(IdlStruct, typename="pe_hybrid_msgs::srv::dds_::PlanTrajectory_Response_"):
    client_guid: uint64 = 0  # echoed by the service
    seq: int64 = 0           # echoed by the service
    success: bool = False
    message: str = ""
    plan_id: uint64 = 0
    cost: float64 = 0.0
    iterations: uint32 = 0
    solve_time: float64 = 0.0
    n_steps: uint32 = 0
