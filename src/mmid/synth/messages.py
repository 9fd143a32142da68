"""Serialized ROS messages as the real drivers publish them, built with numpy.

Event messages never go through a Python object per event: ``dvs_msgs/EventArray`` and
``prophesee_event_msgs/EventArray`` bytes are laid out directly (ROS 1: 13 packed bytes per
event; ROS 2 CDR: aligned, see ``_cdr_events``), and evt3 packets are encoded vectorised.
Small messages (Image, CameraInfo, Imu, EventPacket with its byte blob) use the typestore.
"""

from __future__ import annotations

import struct

import numba
import numpy as np

from mmid.formats.rosmsgs import typestore
from mmid.rig import CameraModel

CDR_LE = b"\x00\x01\x00\x00"


def _stamp(t_us: int) -> tuple[int, int]:
    t = int(t_us)
    return t // 1_000_000, (t % 1_000_000) * 1000


def _header(ros2: bool, t_us: int, frame_id: str, seq: int):
    store = typestore(ros2)
    sec, nsec = _stamp(t_us)
    time = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    if ros2:
        return store.types["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)
    return store.types["std_msgs/msg/Header"](seq=seq, stamp=time, frame_id=frame_id)


def serialize(ros2: bool, msg: object, msgtype: str) -> bytes:
    store = typestore(ros2)
    if ros2:
        return bytes(store.serialize_cdr(msg, msgtype))
    return bytes(store.serialize_ros1(msg, msgtype))


def image(ros2: bool, t_us: int, frame_id: str, seq: int, img: np.ndarray, encoding: str,
          cut: bool = False) -> bytes:
    """sensor_msgs/Image; ``img`` (H, W[, C]) uint8 or uint16 (little-endian). ``cut``: the
    data cut to half (a damaged frame)."""
    store = typestore(ros2)
    h, w = img.shape[:2]
    data = np.ascontiguousarray(img).view(np.uint8).reshape(-1)
    step = data.size // h
    if cut:
        data = data[:data.size // 2].copy()
    msg = store.types["sensor_msgs/msg/Image"](
        header=_header(ros2, t_us, frame_id, seq), height=h, width=w, encoding=encoding,
        is_bigendian=0, step=step, data=data)
    return serialize(ros2, msg, "sensor_msgs/msg/Image")


def camera_info(ros2: bool, t_us: int, frame_id: str, seq: int, cam: CameraModel) -> bytes:
    """sensor_msgs/CameraInfo with plumb_bob distortion and P = [K | 0]."""
    store = typestore(ros2)
    p = np.zeros((3, 4))
    p[:, :3] = cam.K
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    fields = {"D": np.asarray(cam.D, dtype=np.float64), "K": cam.K.ravel().astype(np.float64),
              "R": np.eye(3).ravel(), "P": p.ravel()}
    if ros2:
        fields = {k.lower(): v for k, v in fields.items()}
    msg = store.types["sensor_msgs/msg/CameraInfo"](
        header=_header(ros2, t_us, frame_id, seq), height=cam.height, width=cam.width,
        distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **fields)
    return serialize(ros2, msg, "sensor_msgs/msg/CameraInfo")


def imu(ros2: bool, t_us: int, frame_id: str, seq: int, gyro: np.ndarray, accel: np.ndarray
        ) -> bytes:
    """sensor_msgs/Imu without orientation (covariance[0] = -1, as the drivers publish)."""
    store = typestore(ros2)
    vec = store.types["geometry_msgs/msg/Vector3"]
    quat = store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    no_orientation = np.zeros(9)
    no_orientation[0] = -1.0
    msg = store.types["sensor_msgs/msg/Imu"](
        header=_header(ros2, t_us, frame_id, seq), orientation=quat,
        orientation_covariance=no_orientation,
        angular_velocity=vec(x=float(gyro[0]), y=float(gyro[1]), z=float(gyro[2])),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=float(accel[0]), y=float(accel[1]), z=float(accel[2])),
        linear_acceleration_covariance=np.zeros(9))
    return serialize(ros2, msg, "sensor_msgs/msg/Imu")


# ----------------------------------------------------------------------------- event arrays

_ROS1_EVENT = np.dtype([("x", "<u2"), ("y", "<u2"), ("sec", "<u4"), ("nsec", "<u4"), ("p", "u1")])
# ROS 2 CDR: the first element starts 4-aligned (right after the uint32 length), so its
# Time needs no padding; every later one starts at 2 mod 4 and carries 2 bytes before
# Time.sec and 1 byte after the polarity to reach the next uint16.
_CDR_FIRST = np.dtype({"names": ["x", "y", "sec", "nsec", "p"], "formats": ["<u2", "<u2", "<i4", "<u4", "u1"],
                       "offsets": [0, 2, 4, 8, 12], "itemsize": 14})
_CDR_REST = np.dtype({"names": ["x", "y", "sec", "nsec", "p"], "formats": ["<u2", "<u2", "<i4", "<u4", "u1"],
                      "offsets": [0, 2, 6, 10, 14], "itemsize": 16})


def _fill(arr: np.ndarray, t_us: np.ndarray, x: np.ndarray, y: np.ndarray, p: np.ndarray) -> None:
    t = np.asarray(t_us, dtype=np.int64)
    arr["x"] = x
    arr["y"] = y
    arr["sec"] = t // 1_000_000
    arr["nsec"] = (t % 1_000_000) * 1000
    arr["p"] = p


def _cdr_string(s: str, pos: int) -> bytes:
    """A CDR string at 4-aligned ``pos``: length with NUL, bytes, NUL, padding to 4."""
    b = s.encode() + b"\x00"
    out = struct.pack("<I", len(b)) + b
    return out + b"\x00" * ((-(pos + len(out))) % 4)


def event_array(ros2: bool, t_us: int, frame_id: str, seq: int, height: int, width: int,
                ev_t: np.ndarray, ev_x: np.ndarray, ev_y: np.ndarray, ev_p: np.ndarray) -> bytes:
    """dvs_msgs/EventArray or prophesee_event_msgs/EventArray bytes (identical layouts)."""
    n = len(ev_t)
    sec, nsec = _stamp(t_us)
    if not ros2:
        fid = frame_id.encode()
        head = struct.pack("<III I", seq, sec, nsec, len(fid)) + fid
        head += struct.pack("<III", height, width, n)
        body = np.empty(n, dtype=_ROS1_EVENT)
        _fill(body, ev_t, ev_x, ev_y, ev_p)
        return head + body.tobytes()
    head = struct.pack("<iI", sec, nsec)
    head += _cdr_string(frame_id, len(head))
    head += struct.pack("<III", height, width, n)
    if n == 0:
        return CDR_LE + head
    first = np.zeros(1, dtype=_CDR_FIRST)
    rest = np.zeros(n - 1, dtype=_CDR_REST)
    _fill(first, ev_t[:1], ev_x[:1], ev_y[:1], ev_p[:1])
    _fill(rest, ev_t[1:], ev_x[1:], ev_y[1:], ev_p[1:])
    body = first.tobytes() + rest.tobytes()
    # The message ends right after the last polarity byte: no trailing padding.
    end = 13 if n == 1 else 14 + 16 * (n - 2) + 15
    return CDR_LE + head + body[:end]


# ----------------------------------------------------------------------------- evt3

EVT_ADDR_Y, EVT_ADDR_X, EVT_TIME_LOW, EVT_TIME_HIGH = 0x0, 0x2, 0x6, 0x8


def evt3_encode(ev_t: np.ndarray, ev_x: np.ndarray, ev_y: np.ndarray, ev_p: np.ndarray
                ) -> np.ndarray:
    """Encode time-sorted events as EVT 3.0 16-bit words (little-endian), returned as uint8.

    Time is the sensor's µs counter modulo 2**24: TIME_HIGH carries bits 23..12, TIME_LOW bits
    11..0. A packet opens with TIME_HIGH, TIME_LOW and ADDR_Y (as the Metavision driver's
    packets do), so it decodes without earlier packets except for the count of 24-bit wraps;
    after that a word is written only where its field changes. Every event is one ADDR_X word
    (polarity in bit 11); vectorised words (VECT_12 etc.) are not used.
    """
    t = np.asarray(ev_t, dtype=np.int64) & 0xFFFFFF
    n = t.size
    if n == 0:
        return np.zeros(0, dtype=np.uint8)
    high = t >> 12
    low = t & 0xFFF
    y = np.asarray(ev_y, dtype=np.int64)
    first = np.zeros(n, dtype=bool)
    first[0] = True
    need_high = first.copy()
    need_high[1:] = high[1:] != high[:-1]
    need_low = need_high.copy()
    need_low[1:] |= low[1:] != low[:-1]
    need_y = first.copy()
    need_y[1:] = y[1:] != y[:-1]
    per = need_high.astype(np.int64) + need_low + need_y + 1
    end = np.cumsum(per)
    start = end - per
    words = np.empty(int(end[-1]), dtype="<u2")
    pos = start.copy()
    words[pos[need_high]] = (EVT_TIME_HIGH << 12) | high[need_high]
    pos += need_high
    words[pos[need_low]] = (EVT_TIME_LOW << 12) | low[need_low]
    pos += need_low
    words[pos[need_y]] = (EVT_ADDR_Y << 12) | y[need_y]
    pos += need_y
    p = np.asarray(ev_p, dtype=np.int64) & 1
    words[pos] = (EVT_ADDR_X << 12) | (p << 11) | np.asarray(ev_x, dtype=np.int64)
    return words.view(np.uint8)


def evt3_decode_reference(words_u8: np.ndarray) -> tuple[np.ndarray, ...]:
    """Slow, plain decoder of the subset ``evt3_encode`` writes (t mod 2**24, x, y, p).

    For tests only; the pipeline's decoder lives in mmid.ingest.
    """
    w = np.asarray(words_u8, dtype=np.uint8).view("<u2")
    high = low = y = 0
    out = []
    for word in w.tolist():
        kind, val = word >> 12, word & 0xFFF
        if kind == EVT_TIME_HIGH:
            high = val
        elif kind == EVT_TIME_LOW:
            low = val
        elif kind == EVT_ADDR_Y:
            y = val & 0x7FF
        elif kind == EVT_ADDR_X:
            out.append(((high << 12) | low, val & 0x7FF, y, (val >> 11) & 1))
    a = np.array(out, dtype=np.int64).reshape(-1, 4)
    return a[:, 0], a[:, 1], a[:, 2], a[:, 3]


def event_packet(ros2: bool, t_us: int, frame_id: str, seq: int, height: int, width: int,
                 payload: np.ndarray) -> bytes:
    """event_camera_msgs/EventPacket, encoding evt3, time_base 0 (as metavision_driver writes)."""
    store = typestore(ros2)
    msg = store.types["event_camera_msgs/msg/EventPacket"](
        header=_header(ros2, t_us, frame_id, seq), height=height, width=width, seq=seq,
        time_base=0, encoding="evt3", is_bigendian=False, events=payload)
    return serialize(ros2, msg, "event_camera_msgs/msg/EventPacket")


# ----------------------------------------------------------------------------- image layouts
# What realsense2_camera publishes besides rgb8 / 16UC1, directly or through image_transport.

def yuyv_from_rgb(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB -> (H, W, 2) YUYV 4:2:2 (Y0 U Y1 V), BT.601 limited range, the chroma of
    each pixel pair averaged (what the camera's ISP sends as YUYV)."""
    f = np.asarray(rgb, dtype=np.float64) / 255.0
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    y = 16.0 + 65.481 * r + 128.553 * g + 24.966 * b
    u = 128.0 - 37.797 * r - 74.203 * g + 112.0 * b
    v = 128.0 + 112.0 * r - 93.786 * g - 18.214 * b
    h, w = y.shape
    out = np.empty((h, w, 2), dtype=np.uint8)
    out[..., 0] = np.clip(np.rint(y), 0, 255)
    uu = (u[:, 0::2] + u[:, 1::2]) / 2
    vv = (v[:, 0::2] + v[:, 1::2]) / 2
    out[:, 0::2, 1] = np.clip(np.rint(uu), 0, 255)
    out[:, 1::2, 1] = np.clip(np.rint(vv), 0, 255)
    return out


def depth_metres(counts: np.ndarray, scale_m: float) -> np.ndarray:
    """uint16 depth counts as 32FC1 metres (0 stays 0: invalid)."""
    return (np.asarray(counts, dtype=np.float64) * scale_m).astype(np.float32)


def compressed_image(ros2: bool, t_us: int, frame_id: str, seq: int, rgb: np.ndarray,
                     codec: str, quality: int = 95, cut: bool = False) -> bytes:
    """sensor_msgs/CompressedImage as image_transport's ``compressed`` plugin publishes an
    rgb8 image: coded BGR, format ``"rgb8; jpeg compressed bgr8"`` (or png). ``cut``: the
    file cut to 60 % (a damaged frame)."""
    import cv2

    store = typestore(ros2)
    bgr = np.ascontiguousarray(np.asarray(rgb)[:, :, ::-1])
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if codec == "jpeg" else \
        [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, buf = cv2.imencode(".jpg" if codec == "jpeg" else ".png", bgr, params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {codec} image")
    data = np.asarray(buf, dtype=np.uint8).ravel()
    if cut:
        data = data[:data.size * 3 // 5].copy()
    msg = store.types["sensor_msgs/msg/CompressedImage"](
        header=_header(ros2, t_us, frame_id, seq), format=f"rgb8; {codec} compressed bgr8",
        data=data)
    return serialize(ros2, msg, "sensor_msgs/msg/CompressedImage")


def compressed_depth(ros2: bool, t_us: int, frame_id: str, seq: int, counts: np.ndarray,
                     codec: str, encoding: str = "16UC1", scale_m: float = 0.001,
                     ros1_format: bool = False, depth_max: float = 10.0,
                     depth_quantization: float = 100.0) -> bytes:
    """sensor_msgs/CompressedImage as compressed_depth_image_transport publishes depth: the
    12-byte ConfigHeader (format INV_DEPTH = 0, depthParam[2]) then a 16-bit PNG or RVL
    (``uint32 cols, rows``, RVL words). 16UC1 pixels beyond ``depth_max`` become 0, as the
    plugin does; 32FC1 depth goes as quantized inverse depth. ``ros1_format``: the format
    string of the ROS 1 plugin before it named its codec (``"16UC1; compressedDepth"``)."""
    import cv2

    store = typestore(ros2)
    counts = np.asarray(counts, dtype=np.uint16)
    if encoding == "32FC1":
        z = depth_metres(counts, scale_m)
        a = np.float32(depth_quantization * (depth_quantization + 1.0))
        b = np.float32(1.0 - a / np.float32(depth_max))
        with np.errstate(divide="ignore"):
            inv = np.where((z > 0) & (z < depth_max), a / z + b, 0.0)
        pixels = inv.astype(np.uint16)  # the plugin's float to unsigned short: truncation
        header = struct.pack("<iff", 0, float(a), float(b))
    else:
        pixels = counts.copy()
        pixels[pixels > int(depth_max * 1000.0)] = 0
        header = struct.pack("<iff", 0, 0.0, 0.0)
    if codec == "png":
        ok, buf = cv2.imencode(".png", pixels, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            raise ValueError("OpenCV could not encode a 16-bit png")
        body = np.asarray(buf, dtype=np.uint8).tobytes()
    else:
        body = struct.pack("<II", pixels.shape[1], pixels.shape[0]) + rvl_encode(pixels)
    fmt = f"{encoding}; compressedDepth" if ros1_format else f"{encoding}; compressedDepth {codec}"
    msg = store.types["sensor_msgs/msg/CompressedImage"](
        header=_header(ros2, t_us, frame_id, seq), format=fmt,
        data=np.frombuffer(header + body, dtype=np.uint8).copy())
    return serialize(ros2, msg, "sensor_msgs/msg/CompressedImage")


def rvl_encode(pixels: np.ndarray) -> bytes:
    """RvlCodec::CompressRVL of a uint16 image: runs of zeros and of non-zero pixels (zigzag
    deltas), 3-bit groups in 4-bit codes, eight to a little-endian 32-bit word, the first
    code in the word's top nibble."""
    flat = np.ascontiguousarray(pixels, dtype=np.uint16).ravel()
    out = np.zeros(2 * flat.size + 16, dtype=np.uint32)  # the worst case is 1.5 words a pixel
    n = _rvl_encode_kernel(flat, out)
    return out[:n].astype("<u4").tobytes()


@numba.njit(cache=True)
def _rvl_encode_kernel(px, out):  # pragma: no cover
    state = np.zeros(3, dtype=np.int64)  # word, nibbles in it, words written

    def put(value):
        while True:
            nib = value & 7
            value >>= 3
            if value:
                nib |= 8
            state[0] = ((state[0] << 4) | nib) & 0xFFFFFFFF
            state[1] += 1
            if state[1] == 8:
                out[state[2]] = state[0]
                state[2] += 1
                state[1] = 0
                state[0] = 0
            if not value:
                break

    n = px.shape[0]
    i = 0
    prev = 0
    while i < n:
        zeros = 0
        while i < n and px[i] == 0:
            zeros += 1
            i += 1
        put(zeros)
        nonzeros = 0
        j = i
        while j < n and px[j] != 0:
            nonzeros += 1
            j += 1
        put(nonzeros)
        for _ in range(nonzeros):
            cur = np.int64(px[i])
            delta = cur - prev
            put(2 * delta if delta >= 0 else -2 * delta - 1)  # zigzag: (d << 1) ^ (d >> 31)
            prev = cur
            i += 1
    if state[1]:
        out[state[2]] = (state[0] << (4 * (8 - state[1]))) & 0xFFFFFFFF
        state[2] += 1
    return state[2]
