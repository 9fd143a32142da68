"""Write a synthetic recording as the real drivers would have recorded it.

Topics, types and stamps follow the drivers:

- realsense-ros: ``/camera/color/image_raw`` (rgb8), ``/camera/depth/image_rect_raw`` (16UC1,
  mm), their ``camera_info``, ``/camera/imu`` (unified gyro + accel); reference clock.
- rpg_dvs_ros: ``/dvs/events`` (``dvs_msgs/EventArray``, one message per ``packets.davis_us``
  of DAVIS time, header stamp = the last event's ts), ``/dvs/image_raw`` (mono8),
  ``/dvs/imu``, ``/dvs/camera_info``; all in the DAVIS clock.
- EVK4, by ``evk4_driver``: ``prophesee`` = ``/prophesee/camera/cd_events_buffer``
  (``prophesee_event_msgs/EventArray``, packets of ``packets.prophesee_us``, header stamp =
  the first event's ts), or ``metavision_evt3`` = ``/event_camera/events``
  (``event_camera_msgs/EventPacket``, encoding evt3, packets of ``packets.evt3_us``). In evt3
  the 24-bit time field holds the EVK4 clock's µs modulo 2**24 and the header stamp is the
  packet's first event time in the EVK4 clock (whole µs), so a decoder recovers the full
  EVK4-clock time as the value congruent to the decoded counter nearest the header stamp.

The bag's record time of every message is the host clock when it arrived: the moment the
sensor had it (an event packet: the end of its time slice) plus latency and jitter. Messages
are written in record-time order, as a recorder writes them.
"""

from __future__ import annotations

import heapq
import logging
import os
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from mmid.errors import ConfigError
from mmid.formats.rosmsgs import typestore
from mmid.progress import Progress
from mmid.rig import CameraModel
from mmid.synth import messages as msgs
from mmid.synth.clocks import record_times_ns
from mmid.synth.recording import EventStream, FrameStream, ImuStream, SynthRecording

log = logging.getLogger(__name__)

IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
IMU = "sensor_msgs/msg/Imu"

# stream -> (topic, message type, frame_id)
TOPICS: dict[str, tuple[str, str, str]] = {
    "d435i_color": ("/camera/color/image_raw", IMAGE, "camera_color_optical_frame"),
    "d435i_color_info": ("/camera/color/camera_info", INFO, "camera_color_optical_frame"),
    "d435i_depth": ("/camera/depth/image_rect_raw", IMAGE, "camera_depth_optical_frame"),
    "d435i_depth_info": ("/camera/depth/camera_info", INFO, "camera_depth_optical_frame"),
    "d435i_imu": ("/camera/imu", IMU, "camera_imu_optical_frame"),
    "davis_events": ("/dvs/events", "dvs_msgs/msg/EventArray", "dvs"),
    "davis": ("/dvs/image_raw", IMAGE, "dvs"),
    "davis_info": ("/dvs/camera_info", INFO, "dvs"),
    "davis_imu": ("/dvs/imu", IMU, "dvs"),
}
EVK4_TOPICS = {
    "prophesee": ("/prophesee/camera/cd_events_buffer", "prophesee_event_msgs/msg/EventArray",
                  "PropheseeCamera_optical_frame"),
    "metavision_evt3": ("/event_camera/events", "event_camera_msgs/msg/EventPacket", "event_camera"),
}


def topics_for(spec: dict) -> dict[str, tuple[str, str, str]]:
    """The stream -> (topic, type, frame_id) table of a recording."""
    out = dict(TOPICS)
    out["evk4_events"] = EVK4_TOPICS[spec["evk4_driver"]]
    return out


def _packets(t: np.ndarray, slice_us: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split time-sorted stamps into slices of ``slice_us``: (starts, ends, slice end time)."""
    if t.size == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    k = t // slice_us
    cut = np.flatnonzero(np.diff(k)) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [t.size]])
    return starts, ends, (k[starts] + 1) * slice_us


class _Messages:
    """Per stream: record times and a lazy sequence of raw messages; merged in record order.

    Each stream's record times are non-decreasing (a topic is a FIFO), so a k-way merge gives
    the recorder's order without holding every serialized message at once.
    """

    def __init__(self) -> None:
        self.streams: list[tuple[str, np.ndarray, Iterable[bytes]]] = []

    def add(self, record_ns: np.ndarray, stream: str, raws: Iterable[bytes]) -> None:
        self.streams.append((stream, record_ns, raws))

    def counts(self) -> dict[str, int]:
        return {stream: int(t.size) for stream, t, _ in self.streams}

    def ordered(self) -> Iterator[tuple[int, str, bytes]]:
        def one(idx: int, stream: str, t: np.ndarray, raws: Iterable[bytes]) -> Iterator:
            for k, (tt, raw) in enumerate(zip(t.tolist(), raws, strict=True)):
                yield int(tt), idx, k, stream, raw

        merged = heapq.merge(*(one(i, s, t, r) for i, (s, t, r) in enumerate(self.streams)))
        for t, _, _, stream, raw in merged:
            yield t, stream, raw


def build_messages(rec: SynthRecording) -> tuple[Iterator[tuple[int, str, bytes]], dict]:
    """All messages of the bag in record order (lazily serialized), and per-stream counts."""
    spec = rec.spec
    ros2 = spec["bag_format"] != "ros1"
    # The 13th child of the seed: make_arrays uses the first twelve.
    rng = np.random.default_rng(np.random.SeedSequence(spec["seed"]).spawn(13)[12])
    host = int(spec["clocks"]["host_offset_us"])
    lat = spec["latency_us"]
    jit = float(lat["jitter"])
    topics = topics_for(spec)
    out = _Messages()

    def rec_ns(t_ready_ref: np.ndarray, latency: float) -> np.ndarray:
        return record_times_ns(rng, t_ready_ref, host, float(latency), jit)

    # Frames and their camera_info (one per frame, as realsense-ros and rpg_dvs_ros publish).
    for stream, enc, latency in (("d435i_color", "rgb8", lat["d435i_image"]),
                                 ("d435i_depth", "16UC1", lat["d435i_image"]),
                                 ("davis", "mono8", lat["davis"])):
        fs = rec.frames[stream]
        frame_id = topics[stream][2]
        cam = rec.cameras[stream]
        out.add(rec_ns(fs.t_ref, latency), stream, _images(ros2, fs, frame_id, enc))
        out.add(rec_ns(fs.t_ref, latency), f"{stream}_info", _infos(ros2, fs, frame_id, cam))

    for stream, latency in (("d435i_imu", lat["d435i_imu"]), ("davis_imu", lat["davis"])):
        im = rec.imu[stream]
        frame_id = topics[stream][2]
        out.add(rec_ns(im.samples.t_ref_us, latency), stream, _imus(ros2, im, frame_id))

    # Event packets.
    for cam in ("davis", "evk4"):
        e = rec.events[cam]
        stream = f"{cam}_events"
        frame_id = topics[stream][2]
        if cam == "davis":
            kind, slice_us = "dvs", int(spec["packets"]["davis_us"])
        elif spec["evk4_driver"] == "prophesee":
            kind, slice_us = "prophesee", int(spec["packets"]["prophesee_us"])
        else:
            kind, slice_us = "evt3", int(spec["packets"]["evt3_us"])
        starts, ends, slice_end = _packets(e.t, slice_us)
        ready = rec.clocks[cam].to_ref(slice_end)
        out.add(rec_ns(ready, lat[cam]), stream,
                _event_packets(ros2, e, kind, frame_id, starts, ends, cam))
    return out.ordered(), out.counts()


# Lazy serializers (functions, so each binds its own arguments).
def _images(ros2: bool, fs: FrameStream, frame_id: str, enc: str) -> Iterator[bytes]:
    for k, (t, img) in enumerate(zip(fs.t, fs.images, strict=True)):
        yield msgs.image(ros2, int(t), frame_id, k, img, enc)


def _infos(ros2: bool, fs: FrameStream, frame_id: str, cam: CameraModel) -> Iterator[bytes]:
    for k, t in enumerate(fs.t):
        yield msgs.camera_info(ros2, int(t), frame_id, k, cam)


def _imus(ros2: bool, im: ImuStream, frame_id: str) -> Iterator[bytes]:
    for k, (t, g, a) in enumerate(zip(im.t, im.samples.gyro, im.samples.accel, strict=True)):
        yield msgs.imu(ros2, int(t), frame_id, k, g, a)


def _event_packets(ros2: bool, e: EventStream, kind: str, frame_id: str, starts: np.ndarray,
                   ends: np.ndarray, cam: str) -> Iterator[bytes]:
    """The camera's event messages, one per time slice, serialized as they are written."""
    prog = Progress(f"synth packets {cam}", total=len(starts), logger=log)
    for k, (a, b) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        sl = slice(a, b)
        if kind == "evt3":
            payload = msgs.evt3_encode(e.t[sl], e.x[sl], e.y[sl], e.p[sl])
            yield msgs.event_packet(ros2, int(e.t[a]), frame_id, k, e.height, e.width, payload)
        else:
            stamp = int(e.t[b - 1]) if kind == "dvs" else int(e.t[a])
            yield msgs.event_array(ros2, stamp, frame_id, k, e.height, e.width,
                                   e.t[sl], e.x[sl], e.y[sl], e.p[sl])
        prog.update()
    prog.close()


def _write_ros1(path: Path, items: Iterable, topics: dict) -> None:
    store = typestore(False)
    with Writer1(path) as writer:
        conns = {}
        for stream, (topic, msgtype, _) in topics.items():
            conns[stream] = writer.add_connection(topic, msgtype, typestore=store)
        for t, stream, raw in items:
            writer.write(conns[stream], t, raw)


def _write_ros2(path: Path, items: Iterable, topics: dict, storage: StoragePlugin) -> None:
    store = typestore(True)
    writer = Writer2(path, version=8, storage_plugin=storage)
    with writer:
        conns = {}
        for stream, (topic, msgtype, _) in topics.items():
            conns[stream] = writer.add_connection(topic, msgtype, typestore=store)
        for t, stream, raw in items:
            writer.write(conns[stream], t, raw)


def write_bag(rec: SynthRecording, bag_dir: Path) -> tuple[Path, dict[str, int]]:
    """Write the bag into ``bag_dir`` (replaced atomically).

    ROS 1: ``bag_dir/<id>.bag``. ROS 2: ``bag_dir`` is the rosbag2 directory itself.
    Returns the path readers open and the message count per stream.
    """
    spec = rec.spec
    fmt = spec["bag_format"]
    items, counts = build_messages(rec)
    topics = topics_for(spec)
    bag_dir = Path(bag_dir)
    stage = bag_dir.parent / f".{bag_dir.name}.stage-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)
    try:
        # rosbag2 names its storage file after the directory, so stage under the final name.
        inner = stage / bag_dir.name
        if fmt == "ros1":
            inner.mkdir()
            _write_ros1(inner / f"{spec['id']}.bag", items, topics)
        elif fmt == "mcap":
            _write_ros2(inner, items, topics, StoragePlugin.MCAP)
        elif fmt == "db3":
            _write_ros2(inner, items, topics, StoragePlugin.SQLITE3)
        else:
            raise ConfigError(f"synth {spec['id']!r}: unknown bag_format {fmt!r}")
        if bag_dir.exists():
            shutil.rmtree(bag_dir)
        os.replace(inner, bag_dir)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return (bag_dir / f"{spec['id']}.bag" if fmt == "ros1" else bag_dir), counts
