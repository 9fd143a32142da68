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

A row's ``recorder`` settings (``mmid.synth.spec.RECORDER``) record the same recording in
another layout: colour as bgr8, YUYV or through image_transport's ``compressed`` (JPEG, PNG),
depth as 32FC1 metres or through ``compressedDepth`` (PNG, RVL; ROS 2 or ROS 1 format
string), ``aligned_depth_to_color`` besides, split gyro and accel topics, and any container
of ``mmid.synth.bags``. The messages every layout shares keep their record times, so a
variant and its plain twin differ only in what the variant changes.
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import os
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from mmid.errors import ConfigError
from mmid.formats.files import raise_if_disk_full
from mmid.formats.rosmsgs import typestore
from mmid.progress import Progress
from mmid.rig import CameraModel, invert_transform
from mmid.synth import messages as msgs
from mmid.synth.bags import Container, Ros1Writer, write_container
from mmid.synth.clocks import record_times_ns
from mmid.synth.recording import EventStream, FrameStream, ImuStream, SynthRecording
from mmid.synth.spill import SpilledArray, blocks

log = logging.getLogger(__name__)

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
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


# realsense2_camera's other layouts of the same streams
VARIANT_TOPICS: dict[str, tuple[str, str, str]] = {
    "d435i_color_compressed": ("/camera/color/image_raw/compressed", COMPRESSED,
                               "camera_color_optical_frame"),
    "d435i_depth_compressed": ("/camera/depth/image_rect_raw/compressedDepth", COMPRESSED,
                               "camera_depth_optical_frame"),
    "d435i_aligned_depth": ("/camera/aligned_depth_to_color/image_raw", IMAGE,
                            "camera_color_optical_frame"),
    "d435i_aligned_depth_info": ("/camera/aligned_depth_to_color/camera_info", INFO,
                                 "camera_color_optical_frame"),
    "d435i_gyro": ("/camera/gyro/sample", IMU, "camera_gyro_optical_frame"),
    "d435i_accel": ("/camera/accel/sample", IMU, "camera_accel_optical_frame"),
}


def topics_for(spec: dict) -> dict[str, tuple[str, str, str]]:
    """The stream -> (topic, type, frame_id) table of a recording."""
    out = dict(TOPICS)
    out["evk4_events"] = EVK4_TOPICS[spec["evk4_driver"]]
    r = spec.get("recorder")
    if r is None:
        return out
    if r["color"] in ("jpeg", "png"):
        out["d435i_color"] = VARIANT_TOPICS["d435i_color_compressed"]
    if r["depth"] in ("png", "rvl", "png_ros1"):
        out["d435i_depth"] = VARIANT_TOPICS["d435i_depth_compressed"]
    if r["imu"] == "split":
        del out["d435i_imu"]
        out["d435i_gyro"] = VARIANT_TOPICS["d435i_gyro"]
        out["d435i_accel"] = VARIANT_TOPICS["d435i_accel"]
    if r["aligned_depth"]:
        out["d435i_aligned_depth"] = VARIANT_TOPICS["d435i_aligned_depth"]
        out["d435i_aligned_depth_info"] = VARIANT_TOPICS["d435i_aligned_depth_info"]
    return out


def container_for(spec: dict) -> Container:
    """How the row's recorder stored the bag (the defaults: rosbags' writers)."""
    r = spec.get("recorder")
    c = Container(format=spec["bag_format"])
    if r is None:
        return c
    c = Container(format=spec["bag_format"], chunks=r["chunks"], chunked=r["chunked"],
                  indexed=r["indexed"], schemas=r["schemas"], metadata=r["metadata"],
                  metadata_version=r["metadata_version"], split_ns=int(round(r["split_s"] * 1e9)))
    c.check(f"synth {spec['id']!r}")
    return c


def _packets(t: np.ndarray | SpilledArray, slice_us: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split time-sorted stamps into slices of ``slice_us``: (starts, ends, slice end time).

    Read block by block, so only the packet table (one row a packet) is held."""
    starts, first_k = [], []
    last = None
    for a, block in blocks(t):
        k = block // slice_us
        new = np.flatnonzero(np.diff(k)) + 1
        if last is None or k[0] != last:
            new = np.concatenate([[0], new])
        starts.append(a + new)
        first_k.append(k[new])
        last = k[-1]
    if not starts:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    st = np.concatenate(starts).astype(np.int64)
    ends = np.concatenate([st[1:], [len(t)]]).astype(np.int64)
    return st, ends, (np.concatenate(first_k).astype(np.int64) + 1) * slice_us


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
    # The 13th child of the seed, which make_arrays leaves to the writer.
    rng = np.random.default_rng(np.random.SeedSequence(spec["seed"]).spawn(13)[12])
    host = int(spec["clocks"]["host_offset_us"])
    lat = spec["latency_us"]
    jit = float(lat["jitter"])
    topics = topics_for(spec)
    out = _Messages()

    def rec_ns(t_ready_ref: np.ndarray, latency: float) -> np.ndarray:
        return record_times_ns(rng, t_ready_ref, host, float(latency), jit)

    r = spec.get("recorder") or {}
    scale = rec.depth_scale_m
    # Frames and their camera_info (one per frame, as realsense-ros and rpg_dvs_ros publish).
    for stream, enc, latency in (("d435i_color", r.get("color", "rgb8"), lat["d435i_image"]),
                                 ("d435i_depth", r.get("depth", "16UC1"), lat["d435i_image"]),
                                 ("davis", "mono8", lat["davis"])):
        fs = rec.frames[stream]
        frame_id = topics[stream][2]
        cam = rec.cameras[stream]
        t_img, t_info = rec_ns(fs.t_ref, latency), rec_ns(fs.t_ref, latency)
        keep, cut = np.ones(len(fs.t), dtype=bool), frozenset()
        if stream == "d435i_color" and r:
            fs, keep, cut = _colour_faults(fs, r)
        out.add(t_img[keep], stream, _kept(keep, _images(
            ros2, fs, frame_id, enc, scale, int(r.get("jpeg_quality", 95)),
            depth=stream == "d435i_depth", cut=cut)))
        out.add(t_info[keep], f"{stream}_info", _kept(keep, _infos(ros2, fs, frame_id, cam)))

    for stream, latency in (("d435i_imu", lat["d435i_imu"]), ("davis_imu", lat["davis"])):
        im = rec.imu[stream]
        frame_id = topics[stream if stream in topics else "d435i_gyro"][2]
        t_rec = rec_ns(im.samples.t_ref_us, latency)
        half = len(im.t) // 2
        if stream == "d435i_imu" and r.get("late_imu_us"):  # the recorder stalls once
            t_rec[half] += int(r["late_imu_us"]) * 1000
            t_rec = np.maximum.accumulate(t_rec)  # a topic is a FIFO
        if stream == "davis_imu" and r.get("clock_jump_us"):  # the sensor's clock steps
            im = dataclasses.replace(im, t=im.t + np.where(
                np.arange(len(im.t)) >= half, int(r["clock_jump_us"]), 0))
        if stream == "d435i_imu" and r.get("imu") == "split":
            # realsense2_camera with unite_imu_method off: gyro at the IMU rate, accel at a
            # lower one, each message carrying its own sensor only
            every = int(r["accel_every"])
            out.add(t_rec, "d435i_gyro", _imus(ros2, im, frame_id, part="gyro"))
            out.add(t_rec[::every], "d435i_accel",
                    _imus(ros2, im, topics["d435i_accel"][2], part="accel", every=every))
        else:
            out.add(t_rec, stream, _imus(ros2, im, frame_id))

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

    if r.get("aligned_depth"):  # drawn after every other stream: those keep their times
        fs = rec.frames["d435i_depth"]
        color = rec.cameras["d435i_color"]
        t_rec = rec_ns(fs.t_ref, lat["d435i_image"])
        out.add(t_rec, "d435i_aligned_depth", _aligned(ros2, rec, topics["d435i_aligned_depth"][2]))
        out.add(t_rec, "d435i_aligned_depth_info",
                _infos(ros2, fs, topics["d435i_aligned_depth_info"][2], color))
    return out.ordered(), out.counts()


def _colour_faults(fs: FrameStream, r: dict) -> tuple[FrameStream, np.ndarray, frozenset]:
    """The recorder's colour faults: frames lost mid-way (``keep``), frames stamped with
    the frame before's stamp, frames whose data is cut (``cut``: their indices)."""
    n = len(fs.t)
    keep = np.ones(n, dtype=bool)
    lost = int(r["drop_frames"])
    keep[n // 2:n // 2 + lost] = False
    t = fs.t.copy()
    for j in range(int(r["duplicate_stamps"])):
        i = n // 2 + lost + 2 + 2 * j
        if i < n:
            t[i] = t[i - 1]
    cut = frozenset(n // 4 + j for j in range(int(r["corrupt_frames"])))
    return dataclasses.replace(fs, t=t), keep, cut


def _kept(keep: np.ndarray, raws: Iterator[bytes]) -> Iterator[bytes]:
    for k, raw in zip(keep, raws, strict=True):
        if k:
            yield raw


# Lazy serializers (functions, so each binds its own arguments).
def _images(ros2: bool, fs: FrameStream, frame_id: str, enc: str, scale_m: float = 0.001,
            quality: int = 95, depth: bool = False, cut: frozenset = frozenset()
            ) -> Iterator[bytes]:
    for k, (t, img) in enumerate(zip(fs.t, fs.images, strict=True)):
        t, bad = int(t), k in cut
        if depth and enc in ("png", "rvl", "png_ros1"):
            yield msgs.compressed_depth(ros2, t, frame_id, k, img, enc.removesuffix("_ros1"),
                                        scale_m=scale_m, ros1_format=enc == "png_ros1")
        elif enc in ("jpeg", "png"):
            yield msgs.compressed_image(ros2, t, frame_id, k, img, enc, quality, cut=bad)
        elif enc == "bgr8":
            yield msgs.image(ros2, t, frame_id, k, img[:, :, ::-1], enc, cut=bad)
        elif enc == "yuyv":  # realsense-ros 4 names YUYV yuv422_yuy2
            yield msgs.image(ros2, t, frame_id, k, msgs.yuyv_from_rgb(img), "yuv422_yuy2",
                             cut=bad)
        elif enc == "32FC1":
            yield msgs.image(ros2, t, frame_id, k, msgs.depth_metres(img, scale_m), enc)
        else:
            yield msgs.image(ros2, t, frame_id, k, img, enc, cut=bad)


def aligned_depth(depth_mm: np.ndarray, depth_cam: CameraModel, color_cam: CameraModel,
                  T_color_depth: np.ndarray) -> np.ndarray:  # noqa: N803 - the transform's name
    """A depth frame as librealsense's align-to-colour makes it: each valid depth pixel's
    corners (u -/+ 0.5, v -/+ 0.5) lifted to its depth, moved into the colour camera and
    projected; the colour pixels between them take its depth, the nearest where several do
    (uint16 counts in the colour camera's geometry, 0 where no depth pixel lands)."""
    h, w = depth_mm.shape
    z = depth_mm.astype(np.float64).ravel()
    ok = np.flatnonzero(z > 0)
    u = (ok % w).astype(np.float64)
    v = (ok // w).astype(np.float64)
    corners = []
    for du in (-0.5, 0.5):
        rays = depth_cam.undistort_points(np.stack([u + du, v + du], axis=1))
        pts = np.column_stack([rays * z[ok, None], z[ok]])
        pts = pts @ T_color_depth[:3, :3].T + T_color_depth[:3, 3]
        corners.append(color_cam.project(pts))
    (uv0, zc), (uv1, _) = corners
    with np.errstate(invalid="ignore"):
        u0 = np.rint(np.minimum(uv0[:, 0], uv1[:, 0])).astype(np.int64)
        u1 = np.rint(np.maximum(uv0[:, 0], uv1[:, 0])).astype(np.int64)
        v0 = np.rint(np.minimum(uv0[:, 1], uv1[:, 1])).astype(np.int64)
        v1 = np.rint(np.maximum(uv0[:, 1], uv1[:, 1])).astype(np.int64)
    good = (zc > 0) & np.isfinite(uv0).all(axis=1) & np.isfinite(uv1).all(axis=1)
    val = np.clip(np.rint(zc), 1, 65534).astype(np.uint16)
    out = np.full(color_cam.height * color_cam.width, 65535, dtype=np.uint16)
    span = int(max(1, (u1 - u0)[good].max(initial=0) + 1, (v1 - v0)[good].max(initial=0) + 1))
    for dv in range(span):
        for du in range(span):
            x, y = u0 + du, v0 + dv
            hit = good & (x <= u1) & (y <= v1) & (x >= 0) & (x < color_cam.width) & (y >= 0) \
                & (y < color_cam.height)
            np.minimum.at(out, y[hit] * color_cam.width + x[hit], val[hit])
    out[out == 65535] = 0
    return out.reshape(color_cam.height, color_cam.width)


def _aligned(ros2: bool, rec: SynthRecording, frame_id: str) -> Iterator[bytes]:
    fs = rec.frames["d435i_depth"]
    T = invert_transform(rec.T_rig_sensor["d435i_color"]) @ rec.T_rig_sensor["d435i_depth"]  # noqa: N806
    for k, (t, img) in enumerate(zip(fs.t, fs.images, strict=True)):
        yield msgs.image(ros2, int(t), frame_id, k,
                         aligned_depth(img, rec.cameras["d435i_depth"],
                                       rec.cameras["d435i_color"], T), "16UC1")


def _infos(ros2: bool, fs: FrameStream, frame_id: str, cam: CameraModel) -> Iterator[bytes]:
    for k, t in enumerate(fs.t):
        yield msgs.camera_info(ros2, int(t), frame_id, k, cam)


def _imus(ros2: bool, im: ImuStream, frame_id: str, part: str = "both", every: int = 1
          ) -> Iterator[bytes]:
    zero = np.zeros(3)
    rows = zip(im.t[::every], im.samples.gyro[::every], im.samples.accel[::every], strict=True)
    for k, (t, g, a) in enumerate(rows):
        yield msgs.imu(ros2, int(t), frame_id, k, zero if part == "accel" else g,
                       zero if part == "gyro" else a)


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
    with Ros1Writer(path) as writer:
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
    container = container_for(spec)
    bag_dir = Path(bag_dir)
    bag_dir.parent.mkdir(parents=True, exist_ok=True)
    # One synth job writes a bag at a time: stages of other processes are a killed run's.
    for stale in bag_dir.parent.glob(f".{bag_dir.name}.stage-*"):
        shutil.rmtree(stale, ignore_errors=True)
    stage = bag_dir.parent / f".{bag_dir.name}.stage-{os.getpid()}"
    try:
        stage.mkdir()
        # rosbag2 names its storage file after the directory, so stage under the final name.
        inner = stage / bag_dir.name
        conns = {k: (v[0], v[1]) for k, v in topics.items()}
        if not container.is_default:
            if fmt == "ros1":
                inner.mkdir()
                target = inner / (spec["id"] if container.split_ns else f"{spec['id']}.bag")
                write_container(target, items, conns, container, name=spec["id"])
                if container.split_ns:  # the split files beside each other in the bag folder
                    for f in sorted(target.iterdir()):
                        os.replace(f, inner / f.name)
                    target.rmdir()
            else:
                write_container(inner, items, conns, container)
        elif fmt == "ros1":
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
    except OSError as e:
        raise_if_disk_full(e, bag_dir)
        raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    single_ros1 = fmt == "ros1" and not container.split_ns
    return (bag_dir / f"{spec['id']}.bag" if single_ros1 else bag_dir), counts
