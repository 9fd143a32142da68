"""The layout each stream of a recording comes in, as ``mmid inspect`` names it.

A frame topic's layout is what its first message shows (``mmid.formats.images.layout_of``:
raw rgb8 / bgr8 / YUYV / 16UC1 / 32FC1, image_transport compressed JPEG or PNG,
compressedDepth PNG or RVL with its format string's style); an event topic's its message
type and, for packets, the first one's encoding; an IMU's one topic or separate gyro and
accel topics.
"""

from __future__ import annotations

from mmid.formats.images import layout_of
from mmid.formats.rosmsgs import EVENT_ARRAY_TYPES
from mmid.ingest import decoders as dec
from mmid.ingest.bagio import Bag
from mmid.ingest.streams import Plan


def _first(b: Bag, topic: str) -> bytes | memoryview | None:
    it = b.messages({topic})
    try:
        return next(it)[2]
    except StopIteration:
        return None
    finally:
        it.close()


def stream_layouts(b: Bag, plan: Plan) -> dict[str, str]:
    """topic -> its layout, for every topic the plan maps."""
    out: dict[str, str] = {}
    for topic in plan.frames.values():
        raw = _first(b, topic)
        msgtype = b.topics[topic].msgtype
        if raw is None:
            out[topic] = f"{msgtype}, no message"
            continue
        try:
            out[topic] = layout_of(msgtype, b.deserialize(raw, msgtype))
        except Exception as exc:  # a first message that does not read: the ingest names it
            out[topic] = f"{msgtype}, first message unreadable ({type(exc).__name__})"
    for topic in plan.events.values():
        msgtype = b.topics[topic].msgtype
        if msgtype in EVENT_ARRAY_TYPES:
            out[topic] = "event array (x, y, ts, polarity per event)"
            continue
        raw = _first(b, topic)
        try:
            enc = dec.parse_packet(raw, b.ros2).encoding if raw is not None else "no message"
        except dec.DecodeError:
            enc = "first message unreadable"
        out[topic] = f"event packet, encoding {enc}"
    for topic in plan.imu.values():
        out[topic] = "one sensor_msgs/Imu topic (gyro and accel)"
    for pair in plan.imu_split.values():
        for role, topic in pair.items():
            out[topic] = f"separate {role} topic (merged onto the gyro times)"
    for topic in plan.camera_info.values():
        out[topic] = "sensor_msgs/CameraInfo"
    return out
