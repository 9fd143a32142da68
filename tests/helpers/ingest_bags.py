"""Bags and messages built for the ingest tests: real writers, known content."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from mmid.formats.rosmsgs import typestore
from mmid.synth.bags import Container, write_container

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real"
T0 = 1_000_000_000  # µs, sensor clocks of a synthetic rig


def store(ros2: bool):
    return typestore(ros2)


def header(ts, stamp_us: int, frame_id: str = "cam", seq: int = 0):
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    stamp = T(sec=stamp_us // 1_000_000, nanosec=(stamp_us % 1_000_000) * 1000)
    if "seq" in H.__dataclass_fields__:
        return H(seq=seq, stamp=stamp, frame_id=frame_id)
    return H(stamp=stamp, frame_id=frame_id)


def event_array(ts, pkg: str, t_us, x, y, p, width=346, height=260, stamp_us=None):
    T = ts.types["builtin_interfaces/msg/Time"]
    Ev = ts.types[f"{pkg}/msg/Event"]
    EA = ts.types[f"{pkg}/msg/EventArray"]
    evs = [Ev(x=int(a), y=int(b), ts=T(sec=int(t) // 1_000_000, nanosec=(int(t) % 1_000_000) * 1000),
              polarity=bool(c)) for t, a, b, c in zip(t_us, x, y, p, strict=True)]
    stamp = int(t_us[0]) if stamp_us is None and len(t_us) else (stamp_us or 0)
    return EA(header=header(ts, stamp), height=height, width=width, events=evs)


def packet(ts, payload: bytes, encoding: str, stamp_us: int, width=1280, height=720,
           time_base=0, seq=0, msgtype="event_camera_msgs/msg/EventPacket"):
    P = ts.types[msgtype]
    return P(header=header(ts, stamp_us), height=height, width=width, seq=seq,
             time_base=time_base, encoding=encoding, is_bigendian=False,
             events=np.frombuffer(payload, dtype=np.uint8).copy())


def image(ts, img: np.ndarray, encoding: str, stamp_us: int):
    Img = ts.types["sensor_msgs/msg/Image"]
    h, w = img.shape[:2]
    return Img(header=header(ts, stamp_us), height=h, width=w, encoding=encoding,
               is_bigendian=0, step=img.strides[0],
               data=np.frombuffer(np.ascontiguousarray(img).tobytes(), dtype=np.uint8).copy())


def imu(ts, stamp_us: int, g=(0.0, 0.0, 0.0), a=(0.0, 0.0, 9.81)):
    V = ts.types["geometry_msgs/msg/Vector3"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    Imu = ts.types["sensor_msgs/msg/Imu"]
    z9 = np.zeros(9)
    return Imu(header=header(ts, stamp_us), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
               orientation_covariance=z9, angular_velocity=V(x=g[0], y=g[1], z=g[2]),
               angular_velocity_covariance=z9, linear_acceleration=V(x=a[0], y=a[1], z=a[2]),
               linear_acceleration_covariance=z9)


def camera_info(ts, width: int, height: int, stamp_us: int = 0):
    CI = ts.types["sensor_msgs/msg/CameraInfo"]
    R = ts.types["sensor_msgs/msg/RegionOfInterest"]
    K = np.array([300.0, 0, width / 2, 0, 300.0, height / 2, 0, 0, 1])
    mats = {"D": np.array([-0.1, 0.01, 0.0, 0.0, 0.0]), "K": K, "R": np.eye(3).ravel(),
            "P": np.zeros(12)}
    if "k" in CI.__dataclass_fields__:  # ROS 2 spells the matrices in lower case
        mats = {k.lower(): v for k, v in mats.items()}
    return CI(header=header(ts, stamp_us), height=height, width=width,
              distortion_model="plumb_bob", binning_x=0, binning_y=0,
              roi=R(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False), **mats)


def write_bag(path: Path, fmt: str, messages: list[tuple[str, str, int, object]],
              compression: str | None = None, chunk_bytes: int | None = None,
              container: Container | None = None, serialization: dict | None = None,
              definitions: dict | None = None) -> Path:
    """messages: (topic, msgtype, record time ns, message object | raw bytes). fmt ros1/mcap/db3;
    ``compression`` (ROS 1 only): None, 'lz4' or 'bz2' chunks; ``chunk_bytes`` (ROS 1): the
    chunk size (rosbags' default 1 MiB). ``container``: the recorder's storage variant
    (mmid.synth.bags), written by the synthetic writer's containers; ``serialization`` and
    ``definitions`` per topic, as write_container takes them."""
    ros2 = fmt != "ros1"
    ts = store(ros2)
    if container is not None:
        conns: dict = {}
        items = []
        for topic, msgtype, t_ns, msg in messages:
            conns.setdefault(topic, (topic, msgtype))
            items.append((t_ns, topic, _raw(ts, ros2, msg, msgtype)))
        write_container(Path(path), items, conns, replace(container, format=fmt),
                        name=Path(path).stem, serialization=serialization,
                        definitions=definitions)
        return path
    if fmt == "ros1":
        w = Writer1(path)
        if compression:
            w.set_compression(Writer1.CompressionFormat[compression.upper()])
        if chunk_bytes:
            w.chunk_threshold = chunk_bytes
    else:
        plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
        w = Writer2(path, version=9, storage_plugin=plugin)
    conns = {}
    with w:
        for topic, msgtype, _, _ in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
        for topic, msgtype, t_ns, msg in messages:
            w.write(conns[topic], t_ns, _raw(ts, ros2, msg, msgtype))
    return path


def _raw(ts, ros2: bool, msg: object, msgtype: str) -> bytes:
    if isinstance(msg, bytes | bytearray | memoryview):
        return bytes(msg)
    return bytes(ts.serialize_cdr(msg, msgtype) if ros2 else ts.serialize_ros1(msg, msgtype))


def _events(rng, n, t_start, t_len, w, h):
    t = np.sort(rng.integers(t_start, t_start + t_len, n))
    return t, rng.integers(0, w, n), rng.integers(0, h, n), rng.integers(0, 2, n)


def rig_messages(fmt, split_imu=False, seed=0):
    """Two event cameras, three frame streams, IMUs and camera_info, 0.2 s: the messages
    (topic, type, record ns, message) in record order, and what they hold."""
    ts = store(fmt != "ros1")
    rng = np.random.default_rng(seed)
    msgs, truth = [], {"davis": [], "evk4": [], "rgb": [], "depth": []}
    for k in range(20):  # 10 ms event messages, slightly overlapping in time
        rec = (T0 + 10_000 * k + 12_000) * 1000
        t, x, y, p = _events(rng, 300, T0 + 10_000 * k - 500, 10_500, 346, 260)
        msgs.append(("/dvs/events", "dvs_msgs/msg/EventArray", rec,
                     event_array(ts, "dvs_msgs", t, x, y, p)))
        truth["davis"].append((t, x, y, p))
        t, x, y, p = _events(rng, 500, T0 + 10_000 * k, 10_000, 1280, 720)
        if fmt == "ros1":
            msgs.append(("/prophesee/camera/cd_events_buffer",
                         "prophesee_event_msgs/msg/EventArray", rec + 1,
                         event_array(ts, "prophesee_event_msgs", t, x, y, p, 1280, 720)))
        else:
            msgs.append(("/event_camera/events", "event_camera_msgs/msg/EventPacket", rec + 1,
                         packet(ts, evt3_encode(t, x, y, p), "evt3", int(t[0]))))
        truth["evk4"].append((t, x, y, p))
    for k in range(6):
        stamp = T0 + 33_333 * k
        rgb = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
        depth = rng.integers(0, 5000, (24, 32), dtype=np.uint16)
        grey = rng.integers(0, 256, (26, 34), dtype=np.uint8)
        rec = (stamp + 5000) * 1000
        msgs += [("/camera/color/image_raw", "sensor_msgs/msg/Image", rec,
                  image(ts, rgb[:, :, ::-1].copy(), "bgr8", stamp)),
                 ("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", rec + 1,
                  image(ts, depth, "16UC1", stamp)),
                 ("/dvs/image_raw", "sensor_msgs/msg/Image", rec + 2, image(ts, grey, "mono8", stamp))]
        truth["rgb"].append(rgb)
        truth["depth"].append(depth)
    msgs += [("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", T0 * 1000,
              camera_info(ts, 32, 24)),
             ("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", T0 * 1000,
              camera_info(ts, 32, 24))]
    for k in range(100):  # 500 Hz
        stamp = T0 + 2000 * k
        msgs.append(("/dvs/imu", "sensor_msgs/msg/Imu", (stamp + 300) * 1000,
                     imu(ts, stamp, g=(0.01 * k, 0, 0))))
        if split_imu:
            msgs.append(("/camera/gyro/sample", "sensor_msgs/msg/Imu", (stamp + 200) * 1000,
                         imu(ts, stamp + 1000, g=(0, 0.02 * k, 0), a=(0, 0, 0))))
            if k % 2 == 0:  # accel at half the rate, 1 ms earlier
                msgs.append(("/camera/accel/sample", "sensor_msgs/msg/Imu", (stamp + 100) * 1000,
                             imu(ts, stamp, g=(0, 0, 0), a=(0.001 * stamp, 0, 9.8))))
        else:
            msgs.append(("/camera/imu", "sensor_msgs/msg/Imu", (stamp + 200) * 1000,
                         imu(ts, stamp, g=(0, 0.02 * k, 0))))
    msgs.sort(key=lambda m: m[2])
    return msgs, truth


def rig_bag(path, fmt, split_imu=False, seed=0, compression=None, container=None):
    """``rig_messages`` written as a bag; returns (the path, what it holds)."""
    msgs, truth = rig_messages(fmt, split_imu, seed)
    return write_bag(path, fmt, msgs, compression, container=container), truth



def evt3_encode(t_us, x, y, p, triggers=()) -> bytes:
    """EVT 3.0 words for time-sorted CD events (``triggers``: (t, edge, id) tuples merged in).

    Time goes in as the 24-bit counter (``t mod 2^24``), as a sensor writes it.
    """
    items = [(int(t), 0, int(a), int(b), int(c)) for t, a, b, c in zip(t_us, x, y, p, strict=True)]
    items += [(int(t), 1, int(e), int(i), 0) for t, e, i in triggers]
    items.sort(key=lambda r: (r[0], r[1]))
    words: list[int] = []
    high = low = yy = None
    for t, kind, a, b, c in items:
        tc = t % (1 << 24)
        if high != tc >> 12:
            high = tc >> 12
            words.append(0x8000 | high)
            low = None
        if low != (tc & 0xFFF):
            low = tc & 0xFFF
            words.append(0x6000 | low)
        if kind == 1:
            words.append(0xA000 | (b << 8) | (a & 1))
            continue
        if yy != b:
            yy = b
            words.append(0x0000 | b)
        words.append(0x2000 | (c << 11) | a)
    return np.asarray(words, dtype="<u2").tobytes()


def evt3_reference(words, state=None):
    """Plain-Python EVT 3.0 decoder. Returns (cd list of (t,x,y,p), triggers (t,edge,id), state).

    Time is the 24-bit counter with wraps unwrapped (a drop of the high part by at least half
    its range), starting from 0; no event is emitted before TIME_HIGH then TIME_LOW.
    """
    s = dict(state or {"high": None, "low": None, "loops": 0, "y": None, "bx": None, "pol": 0,
                       "valid": False})
    cd, trig = [], []
    for w in (int(v) for v in words):
        code, v = w >> 12, w & 0xFFF
        if code == 0x8:
            if s["high"] is not None and v < s["high"] and s["high"] - v >= 2048:
                s["loops"] += 1
            s["high"] = v
        elif code == 0x6:
            s["low"] = v
            if s["high"] is not None:
                s["valid"] = True
        else:
            t = ((s["loops"] << 24) + (s["high"] << 12) + s["low"]) if s["valid"] else None
            if code == 0x0:
                s["y"] = v & 0x7FF
            elif code == 0x2:
                if t is not None and s["y"] is not None:
                    cd.append((t, v & 0x7FF, s["y"], (v >> 11) & 1))
            elif code == 0x3:
                s["bx"], s["pol"] = v & 0x7FF, (v >> 11) & 1
            elif code in (0x4, 0x5):
                n = 12 if code == 0x4 else 8
                if t is not None and s["y"] is not None and s["bx"] is not None:
                    for b in range(n):
                        if (v >> b) & 1:
                            cd.append((t, s["bx"] + b, s["y"], s["pol"]))
                if s["bx"] is not None:
                    s["bx"] += n
            elif code == 0xA and t is not None:
                trig.append((t, v & 1, (v >> 8) & 0xF))
    return cd, trig, s

