"""Topics to sensor streams: driver defaults, per-recording overrides, and the resolved plan.

A stream is one of four kinds: ``events`` (an event camera), ``frames`` (an image stream),
``imu`` and ``camera_info``. The config lists, per stream, candidate topics in order of
preference (the drivers' defaults); the first candidate present in the bag is used. An IMU
may instead come as separate gyro and accel topics (``imu_split``), merged by interpolating
accel onto the gyro times. The defaults (the drivers' topics) live in the config schema,
mmid/schemas/config/ingest.schema.yaml. Event topics in the bag that no stream claims become camera streams
named after their topic, so a bag with no mapping configured still gets all its events out.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field

from mmid.errors import BagUnsupported, IngestConfigError
from mmid.formats.rosmsgs import EVENT_ARRAY_TYPES, EVENT_PACKET_TYPES

KINDS = ("events", "frames", "imu", "imu_split", "camera_info", "depth_units")

EVENT_TYPES = EVENT_ARRAY_TYPES + EVENT_PACKET_TYPES
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
IMU_TYPES = ("sensor_msgs/msg/Imu",)
INFO_TYPES = ("sensor_msgs/msg/CameraInfo",)
FLOAT_TYPES = ("std_msgs/msg/Float32", "std_msgs/msg/Float64")
ACCEPTED = {"events": EVENT_TYPES, "frames": IMAGE_TYPES, "imu": IMU_TYPES,
            "imu_split": IMU_TYPES, "camera_info": INFO_TYPES, "depth_units": FLOAT_TYPES}


@dataclass
class Plan:
    """Which topic feeds which stream, for one bag."""

    events: dict[str, str] = field(default_factory=dict)
    frames: dict[str, str] = field(default_factory=dict)
    imu: dict[str, str] = field(default_factory=dict)
    imu_split: dict[str, dict[str, str]] = field(default_factory=dict)
    camera_info: dict[str, str] = field(default_factory=dict)
    depth_units: dict[str, str] = field(default_factory=dict)
    auto_events: list[str] = field(default_factory=list)  # streams named after their topic

    def topic_streams(self) -> dict[str, tuple[str, str, str]]:
        """topic -> (kind, stream, role) for every mapped topic."""
        out: dict[str, tuple[str, str, str]] = {}
        for kind in ("events", "frames", "imu", "camera_info", "depth_units"):
            for stream, topic in getattr(self, kind).items():
                out[topic] = (kind, stream, "")
        for stream, pair in self.imu_split.items():
            for role, topic in pair.items():
                out[topic] = ("imu_split", stream, role)
        return out

    def as_dict(self) -> dict:
        return {k: dict(getattr(self, k)) for k in KINDS} | {"auto_events": list(self.auto_events)}


def merge_topics(base: dict, overrides: dict | None) -> dict:
    """``base`` topic mapping with ``overrides`` (same shape) replacing per stream.

    A stream given a topic string or list in ``overrides`` uses only those candidates; a
    stream mapped to ``null`` or ``[]`` is switched off.
    """
    out = copy.deepcopy(base)
    for kind, streams in (overrides or {}).items():
        if kind not in KINDS:
            raise IngestConfigError(f"topic override: unknown stream kind {kind!r} (one of {KINDS})")
        for stream, topics in (streams or {}).items():
            if topics is None:
                topics = []
            elif isinstance(topics, str | dict):
                topics = [topics]
            out.setdefault(kind, {})[stream] = list(topics)
    return out


def topic_stream_name(topic: str) -> str:
    """A stream name for an unmapped event topic: '/event_camera/events' -> 'event_camera_events'."""
    name = re.sub(r"[^A-Za-z0-9]+", "_", topic).strip("_")
    return name or "events"


def plan_streams(topics: dict[str, str], mapping: dict, bag: str = "",
                 unreadable: dict[str, str] | None = None) -> Plan:
    """Resolve ``mapping`` (kind -> stream -> candidate topics) against a bag's topics.

    ``topics`` is topic -> message type; ``unreadable`` topic -> why it cannot be read (an
    unknown type, a definition that does not parse, a serialization other than CDR). The
    topic a stream takes must carry a type that stream can read and be readable, else the
    bag is refused naming topic and type; unreadable topics no stream takes are listed only.
    """
    unreadable = unreadable or {}
    plan = Plan()
    claimed: set[str] = set()
    for kind in KINDS:
        for stream, candidates in (mapping.get(kind) or {}).items():
            for cand in candidates or []:
                if kind == "imu_split":
                    if not isinstance(cand, dict) or set(cand) != {"gyro", "accel"}:
                        raise IngestConfigError(f"imu_split for {stream}: each candidate needs exactly "
                                       f"'gyro' and 'accel' topics, got {cand!r}")
                    if all(t in topics for t in cand.values()) and stream not in plan.imu:
                        for role, t in cand.items():
                            _check_type(bag, t, topics[t], kind, stream + "." + role,
                                        unreadable)
                        plan.imu_split[stream] = dict(cand)
                        claimed.update(cand.values())
                        break
                    continue
                if cand in topics:
                    _check_type(bag, cand, topics[cand], kind, stream, unreadable)
                    getattr(plan, kind)[stream] = cand
                    claimed.add(cand)
                    break
    # a unified IMU topic wins over split topics for the same stream
    for stream in list(plan.imu_split):
        if stream in plan.imu:
            for t in plan.imu_split.pop(stream).values():
                claimed.discard(t)
    for topic, msgtype in sorted(topics.items()):
        if topic not in claimed and msgtype in EVENT_TYPES and topic not in unreadable:
            name = topic_stream_name(topic)
            while name in plan.events:
                name += "_"
            plan.events[name] = topic
            plan.auto_events.append(name)
    return plan


# Topics that more than one driver publishes by default: metavision_driver (EVK4, evt3) and
# libcaer_driver (DAVIS, libcaer_cmp) both use /event_camera/events.
AMBIGUOUS_EVENT_TOPICS = ("/event_camera/events",)
DAVIS_SENSOR = (346, 260)


def camera_of_packets(encoding: str, width: int, height: int) -> str | None:
    """Which camera an event stream's first message shows: 'davis' for libcaer_cmp payloads
    or a 346x260 sensor, 'evk4' for evt3 payloads; None when it does not tell."""
    if encoding == "libcaer_cmp" or (width, height) == DAVIS_SENSOR:
        return "davis"
    if encoding == "evt3":
        return "evk4"
    return None


def resolve_ambiguous(plan: Plan, seen: dict[str, str | None]) -> list[str]:
    """Rename event streams fed by an ambiguous topic after what their messages show.

    ``seen`` is topic -> camera_of_packets(...) of its first message. A stream is renamed only
    when the camera it should be is not fed by another topic. Returns 'topic: old -> new'
    for each rename.
    """
    renamed = []
    for stream, topic in list(plan.events.items()):
        want = seen.get(topic)
        if topic not in AMBIGUOUS_EVENT_TOPICS or want is None or want == stream:
            continue
        if want in plan.events:
            continue
        plan.events = {want if k == stream else k: v for k, v in plan.events.items()}
        if stream in plan.auto_events:
            plan.auto_events.remove(stream)
        renamed.append(f"{topic}: {stream} -> {want}")
    return renamed


def _check_type(bag: str, topic: str, msgtype: str, kind: str, stream: str,
                unreadable: dict[str, str]) -> None:
    if topic in unreadable:
        raise BagUnsupported(f"{bag}: topic {topic}: type {msgtype} cannot be read for "
                             f"{kind} stream {stream!r}: {unreadable[topic]}")
    if msgtype not in ACCEPTED[kind]:
        raise BagUnsupported(f"{bag}: topic {topic}: type {msgtype} cannot feed {kind} stream "
                       f"{stream!r} (accepted: {', '.join(ACCEPTED[kind])})")
