"""Message definitions of the event-camera drivers, registered into rosbags typestores.

Real ROS 2 bags carry no message definitions, and the stock typestores know none of the
event-camera packages, so the project brings its own (as the drivers define them).
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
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


def driver_type_definitions(ros2: bool) -> dict:
    """The drivers' message types as rosbags type definitions."""
    time = "builtin_interfaces/Time" if ros2 else "time"
    types: dict = {}
    for pkg in ("dvs_msgs", "prophesee_event_msgs"):
        types.update(get_types_from_msg(_EVENT.format(time=time), f"{pkg}/msg/Event"))
        types.update(get_types_from_msg(_EVENT_ARRAY.format(pkg=pkg), f"{pkg}/msg/EventArray"))
    for name in EVENT_PACKET_TYPES:
        types.update(get_types_from_msg(_PACKET, name))
    return types


@cache
def typestore(ros2: bool = False) -> Typestore:
    """A typestore with the standard messages plus the event-camera drivers' (cached)."""
    store = get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)
    store.register(driver_type_definitions(ros2))
    return store
