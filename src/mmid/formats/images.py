"""Image messages to arrays, in every layout realsense2_camera (through image_transport) and
the event-camera drivers write.

``sensor_msgs/Image``: ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``/``8UC1``,
``16UC1``/``mono16`` (depth counts), ``32FC1`` (depth in metres, converted to counts with the
depth scale: NaN, inf, 0 and what does not fit 16 bits are 0 = invalid), and YUV 4:2:2:
``yuv422_yuy2``/``yuyv`` (Y0 U Y1 V, realsense-ros 4's YUYV) and ``yuv422``/``uyvy`` (U Y0 V
Y1), turned into RGB with BT.601 limited-range coefficients (OpenCV's).

``sensor_msgs/CompressedImage``, image_transport's ``compressed`` plugin: format
``"<encoding>; jpeg compressed <coding>"`` / ``"...; png compressed ..."`` (ROS 1 and ROS 2),
or a bare ``jpeg``/``png``; colour data is coded BGR unless the coding says ``rgb8``. A JPEG
or PNG must be whole (its end marker), since OpenCV fills what a cut file lacks with grey.
The ``compressedDepth`` plugin: format ``"16UC1; compressedDepth"`` (ROS 1) or
``"<encoding>; compressedDepth png|rvl"`` (ROS 2 and later ROS 1), data = a 12-byte
``ConfigHeader`` (int32 format, float32 depthParam[2]) then a 16-bit PNG or RVL
(``uint32 cols, rows`` then the RVL words); ``32FC1`` depth is carried as quantized inverse
depth ``q``, ``depth = depthParam[0] / (q - depthParam[1])``, ``q = 0`` invalid.

Every decoder checks sizes and names what is wrong by ``ImageDecodeError``. OpenCV is imported
where a layout needs it (YUV, JPEG, PNG), numba where RVL depth does (``mmid.formats.rvl``):
raw layouts and event-only recordings start without them.
"""

from __future__ import annotations

import struct

import numpy as np

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JPEG_MAGIC = b"\xff\xd8"
# what a whole file ends with: OpenCV decodes a file cut short without a word, the missing
# rows grey, so a frame is only whole with its end marker
PNG_END = b"IEND\xaeB`\x82"
JPEG_END = b"\xff\xd9"
DEPTH_HEADER = 12  # compressed_depth_image_transport's ConfigHeader

_RAW = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4),
        "bgra8": (np.uint8, 4), "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1),
        "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1), "32FC1": (np.float32, 1),
        "yuv422_yuy2": (np.uint8, 2), "yuyv": (np.uint8, 2), "yuv422": (np.uint8, 2),
        "uyvy": (np.uint8, 2)}
YUYV = ("yuv422_yuy2", "yuyv")
UYVY = ("yuv422", "uyvy")
RAW_ENCODINGS = tuple(_RAW)


class ImageDecodeError(ValueError):
    """An image message that cannot be decoded (the caller names topic and message)."""


def metres_to_counts(depth_m: np.ndarray, scale_m: float) -> np.ndarray:
    """Depth in metres as uint16 counts of ``scale_m`` (NaN, inf, <= 0 and > 65535 counts:
    0, invalid)."""
    d = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        c = np.rint(d / scale_m)
        bad = ~np.isfinite(c) | (c <= 0) | (c > 65535)
    c[bad] = 0
    return c.astype(np.uint16)


def layout_of(msgtype: str, msg: object) -> str:
    """The layout of an image message, as ``mmid inspect`` names it."""
    if msgtype.endswith("CompressedImage"):
        fmt = str(msg.format)  # type: ignore[attr-defined]
        if "compressedDepth" in fmt:
            enc = fmt.split(";")[0].strip() or "16UC1"
            codec = "rvl" if "compressedDepth rvl" in fmt else "png"
            style = "ROS 2 format string" if "compressedDepth " in fmt else "ROS 1 format string"
            return f"compressedDepth {codec} {enc} ({style})"
        return f"compressed {_codec(fmt, bytes(msg.data[:8]))} ({fmt})"  # type: ignore[attr-defined]
    enc = str(msg.encoding)  # type: ignore[attr-defined]
    if enc in YUYV:
        return f"raw {enc} (YUYV 4:2:2)"
    if enc in UYVY:
        return f"raw {enc} (UYVY 4:2:2)"
    if enc == "32FC1":
        return "raw 32FC1 (depth in metres)"
    if enc in ("16UC1", "mono16"):
        return f"raw {enc} (16-bit counts)"
    return f"raw {enc}"


def _codec(fmt: str, head: bytes) -> str:
    low = fmt.lower()
    if "jpeg" in low or "jpg" in low:
        return "jpeg"
    if "png" in low:
        return "png"
    return "png" if head.startswith(PNG_MAGIC) else ("jpeg" if head.startswith(JPEG_MAGIC)
                                                     else "unknown")


def decode_image(msg: object, msgtype: str, depth_scale_m: float = 0.001) -> np.ndarray:
    """An Image / CompressedImage message as an array: RGB (H,W,3), grey (H,W) uint8, or depth
    (H,W) uint16 counts (``32FC1`` metres converted with ``depth_scale_m``)."""
    if msgtype.endswith("CompressedImage"):
        return decode_compressed_image(str(msg.format),  # type: ignore[attr-defined]
                                       msg.data, depth_scale_m)  # type: ignore[attr-defined]
    enc = str(msg.encoding)  # type: ignore[attr-defined]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)  # type: ignore[attr-defined]
    data = np.asarray(msg.data, dtype=np.uint8)  # type: ignore[attr-defined]
    if enc not in _RAW:
        raise ImageDecodeError(f"image encoding {enc!r} is not supported "
                               f"({', '.join(_RAW)})")
    dtype, ch = _RAW[enc]
    item = np.dtype(dtype).itemsize
    if h == 0 or w == 0:
        raise ImageDecodeError(f"image of {w}x{h} pixels")
    if enc in YUYV + UYVY and w % 2:
        raise ImageDecodeError(f"{enc} needs an even width, got {w}")
    if step < w * ch * item or len(data) < step * h:
        raise ImageDecodeError(f"{len(data)} bytes with step {step} cannot hold {w}x{h} {enc}")
    rows = data[:step * h].reshape(h, step)[:, :w * ch * item]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")  # type: ignore[attr-defined]
    img = np.ascontiguousarray(rows).view(dt).reshape(h, w, ch).astype(dtype)
    if enc in YUYV + UYVY:
        import cv2

        code = cv2.COLOR_YUV2RGB_YUY2 if enc in YUYV else cv2.COLOR_YUV2RGB_UYVY
        return cv2.cvtColor(img, code)
    if enc == "32FC1":
        return metres_to_counts(img[:, :, 0], depth_scale_m)
    if enc == "bgr8":
        img = img[:, :, ::-1]
    elif enc == "rgba8":
        img = img[:, :, :3]
    elif enc == "bgra8":
        img = img[:, :, 2::-1]
    return np.ascontiguousarray(img[:, :, 0] if ch == 1 else img)


def decode_compressed_image(fmt: str, data: bytes | np.ndarray,
                            depth_scale_m: float = 0.001) -> np.ndarray:
    """A CompressedImage's ``format`` and ``data`` as an array, as ``decode_image`` gives it:
    what a frame kept as recorded (``frames/recorded/``) decodes to."""
    arr = np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes) else \
        np.asarray(data, dtype=np.uint8)
    if "compressedDepth" in fmt:
        return decode_compressed_depth(arr, fmt, depth_scale_m)
    return _decode_compressed(arr, fmt)


def _imdecode(data: np.ndarray, what: str, flags: int | None = None) -> np.ndarray:
    import cv2

    flags = cv2.IMREAD_UNCHANGED if flags is None else flags
    img = cv2.imdecode(data, flags) if len(data) else None
    if img is None:
        raise ImageDecodeError(f"cannot decode the {what} ({len(data)} bytes)")
    return img


def _decode_compressed(data: np.ndarray, fmt: str) -> np.ndarray:
    codec = _codec(fmt, bytes(data[:8]))
    magic, end = (PNG_MAGIC, PNG_END) if codec == "png" else (JPEG_MAGIC, JPEG_END)
    if not bytes(data[:len(magic)]) == magic:
        raise ImageDecodeError(f"format {fmt!r}: the data does not start as a {codec} file")
    if not bytes(data[-16:]).rstrip(b"\0").endswith(end):
        raise ImageDecodeError(f"format {fmt!r}: the {codec} file is cut short (no end "
                               "marker)")
    import cv2

    coding = fmt.split("compressed", 1)[1].strip() if "compressed" in fmt else ""
    if codec == "jpeg" and coding.startswith("bgr"):
        # a colour JPEG straight to RGB: the same pixels as BGR and a swap, one pass fewer
        return _imdecode(data, f"jpeg image (format {fmt!r})", cv2.IMREAD_COLOR_RGB)
    img = _imdecode(data, f"{codec} image (format {fmt!r})")
    if img.ndim == 3 and img.shape[2] == 3:
        return img if coding.startswith("rgb") else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if img.ndim == 3 and img.shape[2] == 4:
        return (img[:, :, :3].copy() if coding.startswith("rgb")
                else cv2.cvtColor(img, cv2.COLOR_BGRA2RGB))
    return img


def decode_compressed_depth(data: np.ndarray, fmt: str, depth_scale_m: float) -> np.ndarray:
    """compressed_depth_image_transport's data (see the module doc) as uint16 counts."""
    enc = fmt.split(";")[0].strip() if ";" in fmt else "16UC1"
    if enc not in ("16UC1", "mono16", "32FC1"):
        raise ImageDecodeError(f"compressedDepth of {enc!r} (read: 16UC1, 32FC1)")
    codec = "rvl" if "compressedDepth rvl" in fmt else "png"
    raw = data.tobytes()
    if codec == "png" and raw.startswith(PNG_MAGIC):
        body, a, b = raw, 0.0, 0.0  # no ConfigHeader: the oldest ROS 1 publisher
    else:
        if len(raw) <= DEPTH_HEADER:
            raise ImageDecodeError(f"compressedDepth data of {len(raw)} bytes, no more than its "
                                   f"{DEPTH_HEADER}-byte header")
        _, a, b = struct.unpack_from("<iff", raw, 0)
        body = raw[DEPTH_HEADER:]
    if codec == "png":
        if not body.startswith(PNG_MAGIC):
            raise ImageDecodeError(f"format {fmt!r}: no PNG after the {DEPTH_HEADER}-byte header")
        if not body.endswith(PNG_END):
            raise ImageDecodeError(f"format {fmt!r}: the PNG is cut short (no IEND chunk)")
        img = _imdecode(np.frombuffer(body, np.uint8), f"compressedDepth PNG ({fmt!r})")
        if img.dtype != np.uint16 or img.ndim != 2:
            raise ImageDecodeError(f"compressedDepth PNG is {img.dtype} {img.shape}, not 16-bit "
                                   "grey")
    else:
        img = decode_rvl(body)
    if enc != "32FC1":
        return img
    if a == 0.0:
        raise ImageDecodeError("32FC1 compressedDepth without its quantization parameters")
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(img > 0, np.float32(a) / (img.astype(np.float32) - np.float32(b)),
                         np.float32(np.nan))
    return metres_to_counts(depth, depth_scale_m)


def decode_rvl(body: bytes) -> np.ndarray:
    """RVL (``uint32 cols, rows``, then 32-bit words of 4-bit variable-length codes: runs of
    zeros and of non-zero pixels, the latter as zigzag deltas) as a uint16 (rows, cols)."""
    if len(body) < 8:
        raise ImageDecodeError(f"RVL data of {len(body)} bytes has no size header")
    cols, rows = struct.unpack_from("<II", body, 0)
    n = int(cols) * int(rows)
    payload = body[8:]
    if n == 0 or cols > 1 << 14 or rows > 1 << 14:
        raise ImageDecodeError(f"RVL image of {cols}x{rows} pixels")
    words = np.frombuffer(payload[:len(payload) // 4 * 4], dtype="<u4")
    from mmid.formats.rvl import rvl_kernel  # numba: only where a recording has RVL depth

    out = np.zeros(n, dtype=np.uint16)
    status = rvl_kernel(words, out)
    if status != 0:
        raise ImageDecodeError(f"RVL data of a {cols}x{rows} image is "
                               + ("cut short" if status == 1 else "damaged (a run past the "
                                                                  "image's end)"))
    return out.reshape(rows, cols)
