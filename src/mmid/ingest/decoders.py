"""Event message decoders: raw serialized bytes to numpy columns, never a Python object per event.

Two message families carry events:

- ``dvs_msgs/EventArray`` and ``prophesee_event_msgs/EventArray``: a header, ``height``,
  ``width`` and an array of ``Event {uint16 x, uint16 y, time ts, bool polarity}``. In ROS 1
  an event is 13 packed bytes; in CDR (ROS 2) the fields are aligned relative to the payload
  start, so the first event takes 14 bytes and every following one 16 (x@0 y@2 sec@6 nsec@10
  p@14). Both are read through numpy structured views. ``t`` is the per-event ``ts``.
- ``event_camera_msgs/EventPacket`` (older name ``event_array_msgs/EventArray``): a header,
  geometry, ``seq``, ``time_base``, ``encoding`` and a byte payload, decoded by encoding:
  ``evt3`` (Prophesee EVT 3.0, compiled loop, decoder state carried across messages),
  ``mono`` (64-bit words: dt ns in bits 0-31, x 32-47, y 48-62, polarity 63; sensor time =
  ``time_base`` + dt, in ns) and ``libcaer_cmp`` (libcaer_driver's 16-bit word format; time =
  ``time_base`` ns + the packet's 24-bit µs offset).

The batch decoders take many messages' payloads at once, so the per-message Python work is
a header parse and a list append; the arithmetic runs once per batch.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numba
import numpy as np

# ---------------------------------------------------------------------------------------------
# Header parsing (a few fields per message, in Python)


class DecodeError(ValueError):
    """A message's bytes do not match its type; the caller adds file, topic and position."""


class EventArrayHeader(NamedTuple):  # a tuple: built once per message, cheaply
    stamp_us: int
    frame_id: str
    height: int
    width: int
    count: int
    offset: int  # byte offset of the first event in the raw message


class PacketHeader(NamedTuple):
    stamp_us: int
    frame_id: str
    height: int
    width: int
    seq: int
    time_base: int
    encoding: str
    is_bigendian: bool
    offset: int  # byte offset of the payload
    size: int  # payload bytes


class _Cursor:
    """Reads ROS 1 (packed) or CDR (aligned, little-endian) fields from a raw message."""

    def __init__(self, raw: bytes | memoryview, cdr: bool) -> None:
        self.raw, self.cdr = raw, cdr
        if cdr:
            if len(raw) < 4:
                raise DecodeError(f"{len(raw)} bytes, shorter than the CDR header")
            if raw[1] != 1:
                raise DecodeError(f"CDR encapsulation {raw[1]} is not little-endian CDR")
        self.pos = 4 if cdr else 0

    def _take(self, fmt: str, size: int) -> int:
        if self.cdr:
            # CDR aligns every primitive to its size, relative to the end of the 4-byte header
            self.pos += -(self.pos - 4) % size
        end = self.pos + size
        if end > len(self.raw):
            raise DecodeError(f"message ends at byte {len(self.raw)}, needed {end}")
        (value,) = struct.unpack_from(fmt, self.raw, self.pos)
        self.pos = end
        return value

    def u8(self) -> int:
        return self._take("<B", 1)

    def u32(self) -> int:
        return self._take("<I", 4)

    def i32(self) -> int:
        return self._take("<i", 4)

    def u64(self) -> int:
        return self._take("<Q", 8)

    def string(self) -> str:
        n = self.u32()
        end = self.pos + n
        if end > len(self.raw):
            raise DecodeError(f"string of {n} bytes runs past the message end ({len(self.raw)})")
        s = bytes(self.raw[self.pos:end])
        self.pos = end
        if self.cdr:
            s = s.rstrip(b"\0")  # CDR strings carry their terminating NUL
        return s.decode("utf-8", errors="replace")

    def header(self) -> tuple[int, str]:
        """std_msgs/Header -> (stamp in µs, frame_id)."""
        if not self.cdr:
            self.u32()  # seq
            sec = self.u32()
        else:
            sec = self.i32()
        nsec = self.u32()
        return sec * 1_000_000 + nsec // 1000, self.string()


_HEAD_ROS1 = struct.Struct("<IIII")  # seq, sec, nsec, frame_id length
_HEAD_CDR = struct.Struct("<4xiII")  # (encapsulation) sec, nsec, frame_id length incl. NUL
_GEOMETRY = struct.Struct("<III")  # height, width, event count


def parse_event_array(raw: bytes | memoryview, cdr: bool) -> EventArrayHeader:
    """Header of a dvs_msgs / prophesee_event_msgs EventArray, checking the payload size.

    A fixed-layout fast path (small packets make this per-message cost matter); the general
    cursor explains what is wrong when the fast path does not fit.
    """
    try:
        if cdr:
            if raw[1] != 1:
                raise struct.error("not little-endian CDR")
            sec, nsec, flen = _HEAD_CDR.unpack_from(raw, 0)
            pos = 16 + flen
            frame = bytes(raw[16:pos]).rstrip(b"\0")
            pos += -(pos - 4) % 4
        else:
            _, sec, nsec, flen = _HEAD_ROS1.unpack_from(raw, 0)
            pos = 16 + flen
            frame = bytes(raw[16:pos])
        height, width, count = _GEOMETRY.unpack_from(raw, pos)
        stamp_us, frame_id, offset = sec * 1_000_000 + nsec // 1000, frame.decode(), pos + 12
    except (struct.error, IndexError, UnicodeDecodeError):
        c = _Cursor(raw, cdr)
        stamp_us, frame_id = c.header()
        height, width, count = c.u32(), c.u32(), c.u32()
        offset = c.pos
    need = _event_array_bytes(count, cdr)
    if offset + need > len(raw):
        raise DecodeError(f"{count} events need {need} bytes after byte {offset}, "
                          f"the message has {len(raw) - offset}")
    return EventArrayHeader(stamp_us, frame_id, height, width, count, offset)


def _event_array_bytes(count: int, cdr: bool) -> int:
    if count == 0:
        return 0
    return 16 * count - 3 if cdr else 13 * count


def parse_packet(raw: bytes | memoryview, cdr: bool) -> PacketHeader:
    """Header of an event_camera_msgs/EventPacket (or event_array_msgs/EventArray)."""
    c = _Cursor(raw, cdr)
    stamp_us, frame_id = c.header()
    height, width = c.u32(), c.u32()
    seq, time_base = c.u64(), c.u64()
    encoding = c.string()
    big = bool(c.u8())
    size = c.u32()
    offset = c.pos
    if offset + size > len(raw):
        raise DecodeError(f"payload of {size} bytes at byte {offset} runs past the message "
                          f"end ({len(raw)})")
    return PacketHeader(stamp_us, frame_id, height, width, seq, time_base, encoding, big,
                        offset, size)


# ---------------------------------------------------------------------------------------------
# EventArray batches (numpy views)

_ROS1_EVENT = np.dtype({"names": ["x", "y", "sec", "nsec", "p"],
                        "formats": ["<u2", "<u2", "<u4", "<u4", "u1"],
                        "offsets": [0, 2, 4, 8, 12], "itemsize": 13})
_CDR_EVENT = np.dtype({"names": ["x", "y", "sec", "nsec", "p"],
                       "formats": ["<u2", "<u2", "<i4", "<u4", "u1"],
                       "offsets": [0, 2, 6, 10, 14], "itemsize": 16})


def event_array_segments(raw: bytes | memoryview, h: EventArrayHeader, cdr: bool) -> list:
    """The bytes of one message's events, laid out as ``_ROS1_EVENT`` or ``_CDR_EVENT`` rows."""
    if h.count == 0:
        return []
    mv = memoryview(raw)
    o = h.offset
    if not cdr:
        return [mv[o:o + 13 * h.count]]
    # the first CDR event is packed 4-aligned (x y sec nsec p); re-lay it as the 16-byte rows
    first = bytes(mv[o:o + 4]) + b"\0\0" + bytes(mv[o + 4:o + 13]) + b"\0"
    if h.count == 1:
        return [first]
    return [first, mv[o + 14:o + 14 + 16 * (h.count - 1) - 1], b"\0"]


@numba.njit(cache=True, nogil=True)
def _array_kernel(rows_sec, rows_nsec, rows_x, rows_y, rows_p, t, x, y, p):  # pragma: no cover
    for i in range(t.shape[0]):
        t[i] = np.int64(rows_sec[i]) * 1_000_000 + np.int64(rows_nsec[i]) // 1000
        x[i] = rows_x[i]
        y[i] = rows_y[i]
        p[i] = 1 if rows_p[i] != 0 else 0


def decode_event_array_batch(segments: list, cdr: bool) -> dict[str, np.ndarray]:
    """Columns ``t x y p`` of the events whose bytes ``segments`` hold, in order."""
    buf = b"".join(segments)
    rows = np.frombuffer(buf, dtype=_CDR_EVENT if cdr else _ROS1_EVENT)
    n = len(rows)
    cols = {"t": np.empty(n, np.int64), "x": np.empty(n, np.uint16),
            "y": np.empty(n, np.uint16), "p": np.empty(n, np.uint8)}
    # one pass over the strided fields instead of a numpy temporary per operation
    _array_kernel(rows["sec"], rows["nsec"], rows["x"], rows["y"], rows["p"],
                  cols["t"], cols["x"], cols["y"], cols["p"])
    return cols


@numba.njit(cache=True, nogil=True, inline="always")
def _u32(b, i):  # pragma: no cover
    return (np.int64(b[i]) | (np.int64(b[i + 1]) << 8) | (np.int64(b[i + 2]) << 16)
            | (np.int64(b[i + 3]) << 24))


@numba.njit(cache=True, nogil=True, inline="always")
def _i32(b, i):  # pragma: no cover
    v = _u32(b, i)
    return v - (1 << 32) if v >= 1 << 31 else v


@numba.njit(cache=True, nogil=True, inline="always")
def _u16(b, i):  # pragma: no cover
    return np.uint16(b[i]) | (np.uint16(b[i + 1]) << 8)


@numba.njit(cache=True, nogil=True)
def _array_spans_kernel(buf, w0, w1, w2, w3, h0, h1, starts, ends, cdr, head, t, x, y, p, n,
                        hi):  # pragma: no cover
    # head[m] = stamp_us, height, width, count, ok (1) of message m = buf[starts[m]:ends[m]]
    # -- the fixed layout of parse_event_array's fast path; ok = 0 where that path would not
    # fit. Events go to t/x/y/p from row n on; hi = (max x, max y) so far. Returns the new n.
    for m in range(starts.shape[0]):
        a = starts[m]
        end = ends[m]
        head[m, 4] = 0
        if end - a < 16 or (cdr and buf[a + 1] != 1):
            continue
        sec = _i32(buf, a + 4) if cdr else _u32(buf, a + 4)
        nsec = _u32(buf, a + 8)
        pos = a + 16 + _u32(buf, a + 12)
        if cdr:
            pos += -(pos - a - 4) % 4
        if pos + 12 > end:
            continue
        count = _u32(buf, pos + 8)
        o = pos + 12
        need = 0 if count == 0 else (16 * count - 3 if cdr else 13 * count)
        if o + need > end or n + count > t.shape[0]:
            continue
        head[m, 0] = sec * 1_000_000 + nsec // 1000
        head[m, 1] = _u32(buf, pos)
        head[m, 2] = _u32(buf, pos + 4)
        head[m, 3] = count
        head[m, 4] = 1
        mx = hi[0]
        my = hi[1]
        if not cdr:
            # sec, nsec: u32 at e+4, e+8 and x, y: u16 at e, e+2 of event k at e = o + 13k,
            # read from the buffer's views at byte offsets 0..3 (w) and 0..1 (h): one load a
            # field instead of one a byte. e = o + k (mod 4), so the events k = i (mod 4)
            # all read from the same views (a function per load would cost ~50x: the views
            # are passed by value)
            # (unsigned indices and views from the message's first row spare numba's
            # negative-index checks: 1.5x the speed)
            tv, xv, yv, pv = t[n:n + count], x[n:n + count], y[n:n + count], p[n:n + count]
            for i in range(4):
                r = (o + i) & 3
                w = w0 if r == 0 else (w1 if r == 1 else (w2 if r == 2 else w3))
                hv = h0 if (o + i) & 1 == 0 else h1
                for k in range(i, count, 4):
                    e = np.uint64(o + 13 * k)
                    q = (e >> np.uint64(2)) + np.uint64(1)
                    tv[k] = (np.int64(w[q]) * 1_000_000
                             + np.int64(np.uint64(w[q + np.uint64(1)]) // np.uint64(1000)))
                    ex = hv[e >> np.uint64(1)]
                    ey = hv[(e >> np.uint64(1)) + np.uint64(1)]
                    xv[k] = ex
                    yv[k] = ey
                    mx = max(mx, np.int64(ex))
                    my = max(my, np.int64(ey))
                    pv[k] = 1 if buf[e + np.uint64(12)] != 0 else 0
        elif count:
            # CDR: the first event packed after the count, the others 16-byte aligned rows
            t[n] = _i32(buf, o + 4) * 1_000_000 + _u32(buf, o + 8) // 1000
            x[n] = _u16(buf, o)
            y[n] = _u16(buf, o + 2)
            mx = max(mx, np.int64(x[n]))
            my = max(my, np.int64(y[n]))
            p[n] = 1 if buf[o + 12] != 0 else 0
            for k in range(1, count):
                e = o + 14 + 16 * (k - 1)
                sec_k = np.int64(_u32(buf, e + 6))
                if sec_k >= 1 << 31:
                    sec_k -= 1 << 32
                t[n + k] = sec_k * 1_000_000 + _u32(buf, e + 10) // 1000
                ex = _u16(buf, e)
                ey = _u16(buf, e + 2)
                x[n + k] = ex
                y[n + k] = ey
                mx = max(mx, np.int64(ex))
                my = max(my, np.int64(ey))
                p[n + k] = 1 if buf[e + 14] != 0 else 0
        hi[0] = mx
        hi[1] = my
        n += count
    return n


def _views(buf: np.ndarray) -> tuple[np.ndarray, ...]:
    """``buf`` (uint8) as u32 arrays starting at bytes 0..3 and u16 arrays at bytes 0..1."""
    n = len(buf)
    w = [buf[k:k + max(0, (n - k) // 4 * 4)].view("<u4") for k in range(4)]
    h = [buf[k:k + max(0, (n - k) // 2 * 2)].view("<u2") for k in range(2)]
    return (*w, *h)


class ArrayBatch(NamedTuple):
    """Decoded EventArray messages: ``head[m]`` = (stamp µs, height, width, event count),
    the events' columns, and their largest x and y (-1 without events)."""

    head: np.ndarray
    cols: dict[str, np.ndarray]
    max_x: int
    max_y: int


def decode_event_array_spans(spans: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                             cdr: bool) -> ArrayBatch | None:
    """Headers and events of many whole EventArray messages in one compiled pass each span.

    ``spans``: (buffer uint8, starts, ends): message m of a span is buffer[starts[m]:ends[m]]
    (a decompressed ROS 1 chunk and its messages' offsets, or joined raw messages). Returns
    None when some message does not fit the fixed layout (the caller then parses message by
    message, which names what is wrong).
    """
    nmsg = sum(len(s) for _, s, _ in spans)
    nbytes = sum(int((e - s).sum()) for _, s, e in spans)
    cap = nbytes // 13 + 1  # an event takes at least 13 bytes
    head = np.zeros((nmsg, 5), dtype=np.int64)
    cols = {"t": np.empty(cap, np.int64), "x": np.empty(cap, np.uint16),
            "y": np.empty(cap, np.uint16), "p": np.empty(cap, np.uint8)}
    hi = np.full(2, -1, dtype=np.int64)
    n = m = 0
    for buf, starts, ends in spans:
        n = _array_spans_kernel(buf, *_views(buf), starts, ends, cdr, head[m:m + len(starts)],
                                cols["t"], cols["x"], cols["y"], cols["p"], n, hi)
        m += len(starts)
    if not head[:, 4].all():
        return None
    return ArrayBatch(head[:, :4], {k: v[:n] for k, v in cols.items()}, int(hi[0]), int(hi[1]))


def joined_span(raws: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw messages joined into one span for ``decode_event_array_spans``."""
    lens = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    bounds = np.zeros(len(raws) + 1, dtype=np.int64)
    np.cumsum(lens, out=bounds[1:])
    return np.frombuffer(b"".join(raws), dtype=np.uint8), bounds[:-1], bounds[1:]


def decode_event_array_messages(raws: list, cdr: bool
                                ) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """``decode_event_array_spans`` of raw messages: (head, columns) or None."""
    res = decode_event_array_spans([joined_span(raws)], cdr)
    return None if res is None else (res.head, res.cols)


# ---------------------------------------------------------------------------------------------
# mono packets

def decode_mono_batch(payloads: list, time_bases: list[int]) -> dict[str, np.ndarray]:
    """Columns of ``mono`` payloads; ``t`` = (time_base + dt) ns, floored to µs."""
    counts = np.array([len(b) // 8 for b in payloads], dtype=np.int64)
    words = np.frombuffer(b"".join(bytes(b[:8 * n]) for b, n in zip(payloads, counts, strict=True)),
                          dtype="<u8")
    base = np.repeat(np.asarray(time_bases, dtype=np.int64), counts)
    dt = (words & np.uint64(0xFFFFFFFF)).astype(np.int64)
    return {"t": (base + dt) // 1000,
            "x": ((words >> np.uint64(32)) & np.uint64(0xFFFF)).astype(np.uint16),
            "y": ((words >> np.uint64(48)) & np.uint64(0x7FFF)).astype(np.uint16),
            "p": (words >> np.uint64(63)).astype(np.uint8)}


# ---------------------------------------------------------------------------------------------
# evt3 (Prophesee EVT 3.0)

EVT3_ADDR_Y, EVT3_ADDR_X, EVT3_VECT_BASE_X, EVT3_VECT_12, EVT3_VECT_8 = 0x0, 0x2, 0x3, 0x4, 0x5
EVT3_TIME_LOW, EVT3_CONTINUED_4, EVT3_TIME_HIGH, EVT3_PADDING = 0x6, 0x7, 0x8, 0x9
EVT3_EXT_TRIGGER, EVT3_OTHERS, EVT3_CONTINUED_12 = 0xA, 0xE, 0xF

# state slots carried across messages
_S_HIGH, _S_LOW, _S_Y, _S_BASE_X, _S_POL, _S_HAS_HIGH, _S_HAS_TIME, _S_HAS_Y, _S_HAS_BASE = range(9)
# counters
C_ORPHAN, C_UNKNOWN, C_WRAPS, C_HIGH_BACK, C_OTHERS = range(5)
EVT3_COUNTERS = ("orphan_events", "unknown_words", "counter_wraps", "time_high_backwards",
                 "other_words")
# the 24-bit counter goes back a little without a wrap now and then; a wrap is a big drop
_WRAP_MIN_DROP = 1 << 11


@numba.njit(cache=True, nogil=True)
def _evt3_kernel(words, start, state, counters, t, x, y, p, tt, tp, tid, ends, k0, n0,
                 pkt_n):  # pragma: no cover
    # ends: the word index where each payload ends; pkt_n[k] gets the CD events decoded up to
    # the end of payload k (n0 + this call's n), from payload k0 on. Returns (i, n, nt, k).
    n = 0
    nt = 0
    k = k0
    nk = ends.shape[0]
    next_end = ends[k] if k < nk else words.shape[0] + 1
    cap = t.shape[0]
    tcap = tt.shape[0]
    high = state[_S_HIGH]
    low = state[_S_LOW]
    ey = state[_S_Y]
    bx = state[_S_BASE_X]
    pol = state[_S_POL]
    has_high = state[_S_HAS_HIGH]
    has_time = state[_S_HAS_TIME]
    has_y = state[_S_HAS_Y]
    has_base = state[_S_HAS_BASE]
    i = start
    nw = words.shape[0]
    while i < nw:
        if n + 12 > cap or nt + 1 > tcap:
            break
        while i >= next_end:
            pkt_n[k] = n0 + n
            k += 1
            next_end = ends[k] if k < nk else nw + 1
        w = np.int64(words[i])
        code = w >> 12
        if code == 0x0:  # ADDR_Y
            ey = w & 0x7FF
            has_y = 1
        elif code == 0x2:  # ADDR_X: one CD event
            if has_time == 1 and has_y == 1:
                t[n] = high | low
                x[n] = w & 0x7FF
                y[n] = ey
                p[n] = (w >> 11) & 1
                n += 1
            else:
                counters[0] += 1
        elif code == 0x3:  # VECT_BASE_X
            bx = w & 0x7FF
            pol = (w >> 11) & 1
            has_base = 1
        elif code == 0x4 or code == 0x5:  # VECT_12 / VECT_8
            nbits = 12 if code == 0x4 else 8
            valid = w & ((1 << nbits) - 1)
            if has_time == 1 and has_y == 1 and has_base == 1:
                tv = high | low
                for b in range(nbits):
                    if (valid >> b) & 1:
                        t[n] = tv
                        x[n] = bx + b
                        y[n] = ey
                        p[n] = pol
                        n += 1
            else:
                for b in range(nbits):
                    counters[0] += (valid >> b) & 1
            bx += nbits
        elif code == 0x6:  # TIME_LOW
            low = w & 0xFFF
            if has_high == 1:
                has_time = 1
        elif code == 0x8:  # TIME_HIGH
            th = w & 0xFFF
            last = (high >> 12) & 0xFFF
            if has_high == 1 and th < last:
                if last - th >= _WRAP_MIN_DROP:
                    high += 1 << 24
                    counters[2] += 1
                else:
                    counters[3] += 1
            high = (high & ~np.int64((1 << 24) - 1)) | (th << 12)
            has_high = 1
        elif code == 0xA:  # EXT_TRIGGER
            if has_time == 1:
                tt[nt] = high | low
                tp[nt] = w & 1
                tid[nt] = (w >> 8) & 0xF
                nt += 1
            else:
                counters[0] += 1
        elif code == 0xE or code == 0x7 or code == 0xF or code == 0x9:
            counters[4] += 1  # OTHERS / CONTINUED / padding: no events
        else:
            counters[1] += 1
        i += 1
    if i >= nw:
        while k < nk:
            pkt_n[k] = n0 + n
            k += 1
    state[_S_HIGH] = high
    state[_S_LOW] = low
    state[_S_Y] = ey
    state[_S_BASE_X] = bx
    state[_S_POL] = pol
    state[_S_HAS_HIGH] = has_high
    state[_S_HAS_TIME] = has_time
    state[_S_HAS_Y] = has_y
    state[_S_HAS_BASE] = has_base
    return i, n, nt, k


class Evt3Decoder:
    """Stateful EVT 3.0 decoder: feed payloads in message order, get columns back.

    ``t`` is the sensor's 24-bit µs counter, unwrapped (a drop of the high 12 bits by at least
    2048 counts is a wrap, +2^24 µs; smaller drops are counted, not unwrapped) and offset by a
    whole number of wraps, ``anchor_us``, chosen by the caller (see ``anchor_to``).
    Events before the stream has a full time (a TIME_HIGH then a TIME_LOW), a row (ADDR_Y)
    or a vector base are orphans: counted and not emitted.
    """

    def __init__(self) -> None:
        self.state = np.zeros(9, dtype=np.int64)
        self.counters = np.zeros(len(EVT3_COUNTERS), dtype=np.int64)
        self.anchor_us: int | None = None
        self.trailing_bytes = 0
        self.packet_events = np.zeros(0, dtype=np.int64)

    def decode(self, payloads: list) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Decode payloads (in message order) -> (CD columns, trigger columns), counter time.
        ``packet_events`` then holds, per payload, the CD events decoded up to its end."""
        parts = []
        for b in payloads:
            if len(b) % 2:
                self.trailing_bytes += 1
                parts.append(bytes(b[:-1]))
            else:
                parts.append(b)
        words = np.frombuffer(b"".join(parts), dtype="<u2")
        ends = np.cumsum([len(b) // 2 for b in parts], dtype=np.int64)
        self.packet_events = np.zeros(len(parts), dtype=np.int64)
        k = 0
        total = 0
        cds, trigs = [], []
        start = 0
        cap = max(1024, 2 * len(words))
        while True:
            t = np.empty(cap, np.int64)
            x = np.empty(cap, np.uint16)
            y = np.empty(cap, np.uint16)
            p = np.empty(cap, np.uint8)
            tcap = max(64, len(words) // 4)
            tt = np.empty(tcap, np.int64)
            tp = np.empty(tcap, np.uint8)
            tid = np.empty(tcap, np.uint8)
            start, n, nt, k = _evt3_kernel(words, start, self.state, self.counters,
                                           t, x, y, p, tt, tp, tid, ends, k, total,
                                           self.packet_events)
            total += n
            cds.append({"t": t[:n], "x": x[:n], "y": y[:n], "p": p[:n]})
            trigs.append({"t": tt[:nt], "p": tp[:nt], "id": tid[:nt]})
            if start >= len(words):
                break
            cap *= 2  # vectors packed denser than two events a word: a bigger buffer
        return _concat(cds), _concat(trigs)

    def anchor_to(self, first_t_counter: int, stamp_us: int) -> int:
        """Fix ``anchor_us``: the whole number of 2^24 µs wraps putting the first decoded time
        nearest the first message's header stamp (so t reads in the clock the header uses)."""
        if self.anchor_us is None:
            k = round((stamp_us - first_t_counter) / (1 << 24))
            self.anchor_us = int(k) << 24
        return self.anchor_us


# ---------------------------------------------------------------------------------------------
# libcaer_cmp (libcaer_driver, DAVIS)

@numba.njit(cache=True, nogil=True)
def _caer_kernel(words, msg_start, time_base, state, t, x, y, p):  # pragma: no cover
    # state: ex, polarity, base_y (carried across packets, like the driver's decoder)
    n = 0
    ex = state[0]
    pol = state[1]
    by = state[2]
    unknown = 0
    for m in range(msg_start.shape[0] - 1):
        high = np.int64(0)
        low = np.int64(0)
        base = time_base[m]
        for i in range(msg_start[m], msg_start[m + 1]):
            w = np.int64(words[i])
            code = w >> 12
            if code == 0:  # TIME_HIGH
                high = (w & 0xFFF) << 12
            elif code == 1:  # TIME_LOW
                low = w & 0xFFF
            elif code == 2:  # ADDR_X
                ex = w & 0x7FF
            elif code == 3:  # ADDR_Y: one event
                t[n] = (base + (high | low) * 1000) // 1000
                x[n] = ex
                y[n] = w & 0x7FF
                p[n] = (w >> 11) & 1
                n += 1
            elif code == 4:  # VECT_BASE_Y
                by = w & 0x7FF
                pol = (w >> 11) & 1
            elif code == 5:  # VECT_8 along y
                tv = (base + (high | low) * 1000) // 1000
                for b in range(8):
                    if (w >> b) & 1:
                        t[n] = tv
                        x[n] = ex
                        y[n] = by + b
                        p[n] = pol
                        n += 1
                by += 8
            else:
                unknown += 1
    state[0] = ex
    state[1] = pol
    state[2] = by
    return n, unknown


class CaerCmpDecoder:
    """libcaer_cmp packets: per packet, time = time_base (ns) + ((high << 12) | low) µs."""

    def __init__(self) -> None:
        self.state = np.zeros(3, dtype=np.int64)
        self.unknown_words = 0

    def decode(self, payloads: list, time_bases: list[int]) -> dict[str, np.ndarray]:
        lens = np.array([len(b) // 2 for b in payloads], dtype=np.int64)
        words = np.frombuffer(b"".join(bytes(b[:2 * k]) for b, k in zip(payloads, lens, strict=True)),
                              dtype="<u2")
        starts = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        cap = 8 * len(words) + 1
        t = np.empty(cap, np.int64)
        x = np.empty(cap, np.uint16)
        y = np.empty(cap, np.uint16)
        p = np.empty(cap, np.uint8)
        n, unknown = _caer_kernel(words, starts, np.asarray(time_bases, dtype=np.int64),
                                  self.state, t, x, y, p)
        self.unknown_words += int(unknown)
        return {"t": t[:n].copy(), "x": x[:n].copy(), "y": y[:n].copy(), "p": p[:n].copy()}


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if len(parts) == 1:
        return {k: v.copy() for k, v in parts[0].items()}
    return {k: np.concatenate([d[k] for d in parts]) for k in parts[0]}
