"""ROS message definitions: the rig's drivers' own, and the definitions a bag carries.

Real ROS 2 bags often carry no message definitions, and the stock typestores know none of
the event-camera or RealSense packages, so the project brings its own (as the drivers define
them): the rig's types never depend on the bag carrying them. A bag may carry definitions
for other types, as ROS 1 connection headers (``.msg`` text with ``MSG:`` sections) or as
rosbag2 schemas (``ros2msg``, or ``ros2idl``: IDL files, several joined under ``IDL:``
headers); ``carried_types`` parses one, and says why it cannot (``DefinitionError``).
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

_EVENT = """
uint16 x
uint16 y
{time} ts
bool polarity
"""

_EVENT_ARRAY = """
std_msgs/Header header
uint32 height
uint32 width
{pkg}/Event[] events
"""

# event_camera_msgs/EventPacket and its older name event_array_msgs/EventArray share a layout.
_PACKET = """
std_msgs/Header header
uint32 height
uint32 width
uint64 seq
uint64 time_base
string encoding
bool is_bigendian
uint8[] events
"""

EVENT_ARRAY_TYPES = ("dvs_msgs/msg/EventArray", "prophesee_event_msgs/msg/EventArray")
EVENT_PACKET_TYPES = ("event_camera_msgs/msg/EventPacket", "event_array_msgs/msg/EventArray")

# realsense2_camera's own messages: ROS 1 (package realsense2_camera) and ROS 2
# (realsense2_camera_msgs) define them apart; none feeds a stream, but a recording of the
# wrapper carries them (extrinsics, IMU info, metadata) and they must not stop it.
_REALSENSE_ROS1 = {
    "realsense2_camera/msg/Extrinsics": "std_msgs/Header header\nfloat64[9] rotation\n"
                                        "float64[3] translation\n",
    "realsense2_camera/msg/IMUInfo": "string frame_id\nfloat64[12] data\n"
                                     "float64[3] noise_variances\nfloat64[3] bias_variances\n",
    "realsense2_camera/msg/Metadata": "std_msgs/Header header\nstring json_data\n",
}
_REALSENSE_ROS2 = {
    "realsense2_camera_msgs/msg/Extrinsics": "float64[9] rotation\nfloat64[3] translation\n",
    "realsense2_camera_msgs/msg/IMUInfo": "std_msgs/Header header\nfloat64[12] data\n"
                                          "float64[3] noise_variances\n"
                                          "float64[3] bias_variances\n",
    "realsense2_camera_msgs/msg/Metadata": "std_msgs/Header header\nstring json_data\n",
    "realsense2_camera_msgs/msg/RGBD": "std_msgs/Header header\nsensor_msgs/Image rgb\n"
                                       "sensor_msgs/Image depth\n"
                                       "sensor_msgs/CameraInfo camera_info\n",
}

# How a bag names its carried definitions: ROS 1 connection headers, rosbag2 schemas.
DEFINITION_FORMATS = ("ros1msg", "ros2msg", "ros2idl")
_IDL_SEPARATOR = "=" * 80 + "\n"


class DefinitionError(ValueError):
    """A carried definition that does not parse (the caller names the topic)."""


def driver_type_definitions(ros2: bool) -> dict:
    """The drivers' message types as rosbags type definitions."""
    time = "builtin_interfaces/Time" if ros2 else "time"
    types: dict = {}
    for pkg in ("dvs_msgs", "prophesee_event_msgs"):
        types.update(get_types_from_msg(_EVENT.format(time=time), f"{pkg}/msg/Event"))
        types.update(get_types_from_msg(_EVENT_ARRAY.format(pkg=pkg), f"{pkg}/msg/EventArray"))
    for name in EVENT_PACKET_TYPES:
        types.update(get_types_from_msg(_PACKET, name))
    for name, text in (_REALSENSE_ROS2 if ros2 else _REALSENSE_ROS1).items():
        types.update(get_types_from_msg(text, name))
    return types


@cache
def typestore(ros2: bool = False) -> Typestore:
    """A typestore with the standard messages plus the rig's drivers' (cached: never
    register into it; ``bag_typestore`` makes one that takes a bag's own types)."""
    return bag_typestore(ros2)


def bag_typestore(ros2: bool) -> Typestore:
    """A fresh typestore with what ``typestore`` knows, for a bag's carried types."""
    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    store.register(driver_type_definitions(ros2))
    return store


def _without_directives(idl: str) -> str:
    """IDL text without its preprocessor lines: rosidl's ``#include "pkg/msg/Dep.idl"`` (the
    included types come as sections of their own) and include guards, which rosbags' IDL
    parser does not take."""
    return "\n".join("" if line.lstrip().startswith("#") else line for line in idl.split("\n"))


def carried_types(fmt: str, text: str, msgtype: str) -> dict:
    """The type definitions a bag carries for ``msgtype`` (format one of
    DEFINITION_FORMATS) as rosbags type definitions; DefinitionError says why not."""
    if fmt not in DEFINITION_FORMATS:
        raise DefinitionError(f"definition format {fmt!r} is none of {', '.join(DEFINITION_FORMATS)}")
    if not text.strip():
        raise DefinitionError("the carried definition is empty")
    try:
        if fmt == "ros2idl":
            if text.startswith(_IDL_SEPARATOR + "IDL: "):
                types: dict = {}
                for part in text.split(_IDL_SEPARATOR)[1:]:
                    head, _, idl = part.partition("\n")
                    if not head.startswith("IDL: "):
                        raise DefinitionError(f"IDL section header {head!r} is not 'IDL: <type>'")
                    types.update(get_types_from_idl(_without_directives(idl)))
            else:
                types = get_types_from_idl(_without_directives(text))
        else:
            types = get_types_from_msg(text, msgtype)
    except DefinitionError:
        raise
    except Exception as exc:  # rosbags' parsers raise several kinds
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise DefinitionError(f"{type(exc).__name__}: {first[:200]}") from None
    if msgtype not in types:
        raise DefinitionError(f"the carried {fmt} definition does not define {msgtype}")
    return types


# ---------------------------------------------------------------------------------------------
# ros2idl: what rosbag2 records for a type known to it by its .idl only

_IDL_BASE = {"bool": "boolean", "byte": "octet", "char": "uint8", "float32": "float",
             "float64": "double", "int8": "int8", "uint8": "uint8", "int16": "int16",
             "uint16": "uint16", "int32": "int32", "uint32": "uint32", "int64": "int64",
             "uint64": "uint64", "string": "string", "wstring": "wstring"}


def _idl_type(node: tuple) -> str:
    kind, spec = int(node[0]), node[1]
    if kind == 1:  # a base type, with its bound for a string
        name, bound = spec
        base = _IDL_BASE[name]
        return f"{base}<{bound}>" if bound and base in ("string", "wstring") else base
    if kind == 2:  # another message
        return "::".join(spec.split("/"))
    raise ValueError(f"no IDL name for {node}")


def _idl_struct(store: Typestore, msgtype: str) -> tuple[str, list[str]]:
    """One type's .idl text as rosidl_adapter writes it, and the types it includes."""
    consts, fields = store.fielddefs[msgtype]
    pkg, sub, name = msgtype.split("/")
    deps: list[str] = []
    typedefs: list[str] = []
    members: list[str] = []
    for fname, node in fields:
        kind, spec = int(node[0]), node[1]
        if kind == 2:
            deps.append(spec)
        if kind in (3, 4):
            inner, size = spec
            if int(inner[0]) == 2:
                deps.append(inner[1])
            base = _idl_type(inner)
            if kind == 3:  # a fixed array: rosidl names it by a typedef
                alias = f"{base.replace('::', '__').replace('<', '_').replace('>', '')}__{size}"
                typedefs.append(f"    typedef {base} {alias}[{size}];")
                members.append(f"      {alias} {fname};")
            else:
                seq = f"sequence<{base}, {size}>" if size else f"sequence<{base}>"
                members.append(f"      {seq} {fname};")
        else:
            members.append(f"      {_idl_type(node)} {fname};")
    lines = [f"// generated from rosidl_adapter/resource/{sub}.idl.em",
             f"// with input from {pkg}/{sub}/{name}.{sub}", ""]
    lines += [f'#include "{d}.idl"' for d in dict.fromkeys(deps)]
    lines += ["", f"module {pkg} {{", f"  module {sub} {{"]
    lines += list(dict.fromkeys(typedefs))
    if consts:
        lines.append(f"    module {name}_Constants {{")
        for cname, ctype, value in consts:
            lit = f'"{value}"' if ctype == "string" else (
                ("TRUE" if value else "FALSE") if ctype == "bool" else repr(value))
            lines.append(f"      const {_idl_type((1, (ctype, 0)))} {cname} = {lit};")
        lines.append("    };")
    lines += ['    @verbatim (language="comment", text=', f'      "{msgtype}, as mmid.synth '
              'writes it")', f"    struct {name} {{",
              *(members or ["      uint8 structure_needs_at_least_one_member;"]),
              "    };", "  };", "};", ""]
    return "\n".join(lines), list(dict.fromkeys(deps))


def ros2idl_definition(store: Typestore, msgtype: str) -> str:
    """The ``ros2idl`` schema rosbag2 records for ``msgtype`` when it knows the type by its
    .idl only: the type's .idl and, depth first, those of every type it uses, each after an
    ``IDL: <type>`` header (rosbag2_cpp's local_message_definition_source)."""
    seen = {msgtype}

    def text_of(t: str) -> str:
        text, deps = _idl_struct(store, t)
        for d in deps:
            if d not in seen:
                seen.add(d)
                text += f"\n{_IDL_SEPARATOR}IDL: {d}\n" + text_of(d)
        return text

    return f"{_IDL_SEPARATOR}IDL: {msgtype}\n" + text_of(msgtype)
