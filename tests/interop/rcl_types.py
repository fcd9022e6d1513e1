"""ROS 2 wire types of rcl_interfaces (Jazzy) for the Cyclone DDS Python binding (cyclonedds 11),
in the style of ros2_types.py and lifecycle_types.py: field for field, in the order of the
.msg/.srv files, final structs (XCDR1), the DDS type names ROS 2 RMWs register.

Messages: ParameterType (the constants), ParameterValue, Parameter, FloatingPointRange,
IntegerRange, ParameterDescriptor (its ranges are bounded sequences, <=1), ListParametersResult,
SetParametersResult.

Services, by the name a node serves them under (~/list_parameters, ...), built by
service_types(srv, cyclone) in the framing of lifecycle_types.service_types:
  cyclone=True   rmw_cyclonedds_cpp: a {uint64 client_guid; int64 seq} header before the
                 ROS fields;
  cyclone=False  rmw_fastrtps_cpp (ros2-client's "Enhanced"): the ROS fields only.
  list_parameters      ListParameters      string[] prefixes, uint64 depth
                                           -> ListParametersResult result
  get_parameters       GetParameters       string[] names -> ParameterValue[] values
  get_parameter_types  GetParameterTypes   string[] names -> uint8[] types
  describe_parameters  DescribeParameters  string[] names -> ParameterDescriptor[] descriptors
  set_parameters       SetParameters       Parameter[] parameters -> SetParametersResult[] results

to_value / from_value convert between a ParameterValue and a Python value.

Importing this module starts no DDS traffic.
"""
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import byte, float64, int64, sequence, uint8, uint64

from lifecycle_types import _HEADER, _New, _struct


class ParameterType:
    """rcl_interfaces/msg/ParameterType: constants only (no struct on the wire)."""
    PARAMETER_NOT_SET = 0
    PARAMETER_BOOL = 1
    PARAMETER_INTEGER = 2
    PARAMETER_DOUBLE = 3
    PARAMETER_STRING = 4
    PARAMETER_BYTE_ARRAY = 5
    PARAMETER_BOOL_ARRAY = 6
    PARAMETER_INTEGER_ARRAY = 7
    PARAMETER_DOUBLE_ARRAY = 8
    PARAMETER_STRING_ARRAY = 9


# the ParameterValue field that carries each type's value
VALUE_FIELD = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
               5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
               8: "double_array_value", 9: "string_array_value"}
TYPE_NAME = {0: "not set", 1: "bool", 2: "integer", 3: "double", 4: "string", 5: "byte array",
             6: "bool array", 7: "integer array", 8: "double array", 9: "string array"}


@final
@dataclass
class ParameterValue(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterValue_"):
    type: uint8 = 0
    bool_value: bool = False
    integer_value: int64 = 0
    double_value: float64 = 0.0
    string_value: str = ""
    byte_array_value: sequence[byte] = field(default_factory=list)
    bool_array_value: sequence[bool] = field(default_factory=list)
    integer_array_value: sequence[int64] = field(default_factory=list)
    double_array_value: sequence[float64] = field(default_factory=list)
    string_array_value: sequence[str] = field(default_factory=list)


@final
@dataclass
class Parameter(IdlStruct, typename="rcl_interfaces::msg::dds_::Parameter_"):
    name: str = ""
    value: ParameterValue = field(default_factory=ParameterValue)


@final
@dataclass
class FloatingPointRange(IdlStruct, typename="rcl_interfaces::msg::dds_::FloatingPointRange_"):
    from_value: float64 = 0.0
    to_value: float64 = 0.0
    step: float64 = 0.0


@final
@dataclass
class IntegerRange(IdlStruct, typename="rcl_interfaces::msg::dds_::IntegerRange_"):
    from_value: int64 = 0
    to_value: int64 = 0
    step: uint64 = 0


@final
@dataclass
class ParameterDescriptor(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterDescriptor_"):
    name: str = ""
    type: uint8 = 0
    description: str = ""
    additional_constraints: str = ""
    read_only: bool = False
    dynamic_typing: bool = False
    floating_point_range: sequence[FloatingPointRange, 1] = field(default_factory=list)
    integer_range: sequence[IntegerRange, 1] = field(default_factory=list)


@final
@dataclass
class ListParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::ListParametersResult_"):
    names: sequence[str] = field(default_factory=list)
    prefixes: sequence[str] = field(default_factory=list)


@final
@dataclass
class SetParametersResult(IdlStruct, typename="rcl_interfaces::msg::dds_::SetParametersResult_"):
    successful: bool = False
    reason: str = ""


DEPTH_RECURSIVE = 0  # ListParameters.srv

# service name on the node -> (service type, request fields, response fields)
SERVICES = {
    "list_parameters": ("ListParameters",
                        [("prefixes", sequence[str], _New(list)), ("depth", uint64, DEPTH_RECURSIVE)],
                        [("result", ListParametersResult, _New(ListParametersResult))]),
    "get_parameters": ("GetParameters",
                       [("names", sequence[str], _New(list))],
                       [("values", sequence[ParameterValue], _New(list))]),
    "get_parameter_types": ("GetParameterTypes",
                            [("names", sequence[str], _New(list))],
                            [("types", sequence[uint8], _New(list))]),
    "describe_parameters": ("DescribeParameters",
                            [("names", sequence[str], _New(list))],
                            [("descriptors", sequence[ParameterDescriptor], _New(list))]),
    "set_parameters": ("SetParameters",
                       [("parameters", sequence[Parameter], _New(list))],
                       [("results", sequence[SetParametersResult], _New(list))]),
}
_made = {}


def service_types(srv, cyclone):
    """(Request, Response) classes of the node's service `srv` in the given framing."""
    name, req, resp = SERVICES[srv]
    key = (name, cyclone)
    if key not in _made:
        head = _HEADER if cyclone else []
        _made[key] = tuple(
            _struct(f"{name}_{part}{'_cyclone' if cyclone else ''}",
                    f"rcl_interfaces::srv::dds_::{name}_{part}_", head + fields)
            for part, fields in (("Request", req), ("Response", resp)))
    return _made[key]


def to_value(v):
    """A ParameterValue as a Python value (None when not set; arrays as lists)."""
    f = VALUE_FIELD.get(v.type)
    if f is None:
        return None
    x = getattr(v, f)
    return list(x) if v.type >= ParameterType.PARAMETER_BYTE_ARRAY else x


def from_value(ptype, x):
    """A ParameterValue of type `ptype` carrying the Python value `x`."""
    if ptype not in VALUE_FIELD:
        return ParameterValue(type=ParameterType.PARAMETER_NOT_SET)
    return ParameterValue(type=ptype, **{VALUE_FIELD[ptype]: x})
