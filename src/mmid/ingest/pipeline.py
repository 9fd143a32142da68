"""The ingest run: one pass over a bag's messages, each routed to its stream's handler.

Handlers stream: events are decoded in batches of consecutive messages and handed to the
sorting Parquet writer, frames are written one at a time into a ``.npy`` sized from the topic's
message count (``mmid.formats.npy.NpyOut``), IMU samples are sorted and written in chunks. Every repair
is counted by a ``Repairs`` record that ends up in report.json.

ROS 1 bags are read as runs (``bagio.MessageRun``: a chunk's consecutive messages of one
topic): an event-array run whose messages repeat no recent one goes to its handler whole,
which batches it exactly as it would batch the messages one by one; everything else goes
message by message, in the same order, so the results, the report and the errors are those
of the one-by-one loop (tests/ingest/test_ingest_runs.py compares the two).
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import logging
from pathlib import Path

import cv2
import numba
import numpy as np
import pyarrow.parquet as pq
import yaml

from mmid.errors import BagCorrupt, BagIncomplete, BagUnsupported
from mmid.formats import arrow
from mmid.formats.files import atomic_path, write_json
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.npy import NpyOut
from mmid.formats.rosmsgs import EVENT_ARRAY_TYPES
from mmid.ingest import decoders as dec
from mmid.ingest.bagio import Bag, MessageRun, open_bag
from mmid.ingest.report import Repairs, rate_hz
from mmid.ingest.store import (
    EVENT_SCHEMA,
    FRAME_SCHEMA,
    IMU_SCHEMA,
    TRIGGER_SCHEMA,
    SortedWriter,
    parquet_options,
    save_npy,
    shrink_npy,
)
from mmid.ingest.streams import (
    AMBIGUOUS_EVENT_TOPICS,
    Plan,
    camera_of_packets,
    merge_topics,
    plan_streams,
    resolve_ambiguous,
)
from mmid.progress import Progress

log = logging.getLogger(__name__)

DUPLICATE_MEMORY = 16  # recent messages per topic a duplicate is looked for among
DUPLICATE_BYTES = 8 << 20  # ... holding at most this many bytes of them
RUN_MIN = 4  # shorter ROS 1 runs (topics interleaved in a chunk) go message by message


@functools.cache
def _section_schema() -> dict:
    from mmid.config import SCHEMA_DIR

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the C loader: ~50x faster
    schema = yaml.load((SCHEMA_DIR / "config" / "ingest.schema.yaml").read_text(),
                       Loader=loader)
    schema.setdefault("type", "object")
    return schema


def default_options(options: dict | None = None) -> dict:
    """``options`` (a config["ingest"] section, possibly partial) with schema defaults filled.

    A ``topics`` mapping given there is merged onto the drivers' defaults per stream (a
    stream listed replaces its candidates; ``[]`` switches it off), so a recording's
    overrides need only name what differs.
    """
    from mmid.config import validate

    opts = validate(dict(options or {}), _section_schema(), "ingest options")
    defaults = _section_schema()["properties"]["topics"]["default"]
    opts["topics"] = merge_topics(defaults, opts["topics"])
    return opts


def _stamp_us(header: object) -> int:
    st = header.stamp  # type: ignore[attr-defined]
    return int(st.sec) * 1_000_000 + int(st.nanosec) // 1000


# ---------------------------------------------------------------------------------------------
# events


class EventHandler:
    """One event camera: batches raw messages, decodes them, filters, sorts and writes."""

    def __init__(self, name: str, topic: str, msgtype: str, bag: Bag, out: Path, opts: dict,
                 executor: cf.Executor, repairs: Repairs) -> None:
        self.name, self.topic, self.msgtype, self.bag = name, topic, msgtype, bag
        self.cdr = bag.ros2
        self.opts, self.repairs = opts, repairs
        self.policies = opts["policies"]
        self.is_array = msgtype in EVENT_ARRAY_TYPES
        size = opts["sensor_size"].get(name)
        self.size_fixed = size is not None
        self.width, self.height = (int(size[0]), int(size[1])) if size else (0, 0)
        self.encoding: str | None = None
        self.batch: list = []  # payloads (packets)
        self.batch_bases: list[int] = []
        self.batch_msgs: list[tuple[int, int, int]] = []  # (message index, record ns, events)
        self.batch_events = 0
        # event arrays: whole messages as spans (buffer, starts, ends) of ROS 1 chunks or of
        # joined raw messages, fed one at a time (raws) or as runs; the batched messages'
        # indices and record times (arrays once decoded), event counts once decoded
        self.spans: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.raws: list = []
        self.raw_idx: list[int] = []
        self.raw_trec: list[int] = []
        self.idx_parts: list[np.ndarray] = []
        self.trec_parts: list[np.ndarray] = []
        self.batch_idx = np.zeros(0, dtype=np.int64)
        self.batch_trec = np.zeros(0, dtype=np.int64)
        self.batch_counts = np.zeros(0, dtype=np.int64)
        self.batch_hi: tuple[int, int] | None = None  # largest x, y of the batch if known
        self.batch_bytes = 0
        self.array_flush_bytes = opts["decode_batch_events"] * (16 if self.cdr else 13)
        self.messages = 0
        self.empty_messages = 0
        self.first_stamp_us: int | None = None
        self._kept: np.ndarray | None = None
        self.evt3: dec.Evt3Decoder | None = None
        self.caer: dec.CaerCmpDecoder | None = None
        common = {"window_us": opts["sort_window_us"], "row_group_rows": opts["row_group_rows"],
                  "late_policy": self.policies["late_events"], "executor": executor,
                  "zstd_level": opts["zstd_level"]}
        self.writer = SortedWriter(IngestLayout(out).events(name), EVENT_SCHEMA,
                                   what=f"{name} events", index_step_us=opts["index_step_us"],
                                   **common)
        self.triggers: SortedWriter | None = None
        self._trigger_common = common
        self.out = out

    def where(self, i: int) -> str:
        return f"{self.bag.path}: topic {self.topic}: message {i}"

    def feed(self, raw: bytes, t_rec: int, i: int) -> None:
        self.messages += 1
        if self.is_array:
            # whole messages are batched; headers and events are parsed in one compiled pass
            self.raws.append(raw)
            self.raw_idx.append(i)
            self.raw_trec.append(t_rec)
            self.batch_bytes += len(raw)
            if self.batch_bytes >= self.array_flush_bytes:
                self.flush()
            return
        try:
            h = dec.parse_packet(raw, self.cdr)
            self._check_encoding(h, i)
            count = h.size  # payload bytes stand in for events when batching
            if count:
                self.batch.append(memoryview(raw)[h.offset:h.offset + h.size])
                self.batch_bases.append(h.time_base)
        except dec.DecodeError as exc:
            raise BagCorrupt(self._invalid(i, t_rec, exc)) from None
        self._geometry(h.width, h.height, i)
        if self.first_stamp_us is None:
            self.first_stamp_us = h.stamp_us
        if count == 0:
            self.empty_messages += 1
            return
        self.batch_msgs.append((i, t_rec, count))
        self.batch_events += count
        limit = self.opts["decode_batch_events"] * 2  # payload bytes: ~2 per event
        if self.batch_events >= limit:
            self.flush()

    takes_runs = property(lambda self: self.is_array)

    def feed_run(self, run: MessageRun, i0: int) -> None:
        """Messages ``i0``.. of the topic as one run: batched as feed() batches them one by
        one (a batch ends at the same message), with no Python work per message."""
        buf = np.frombuffer(run.data, dtype=np.uint8)
        ends_at = np.cumsum(run.ends - run.starts)  # bytes of the run up to each message
        pos, n = 0, len(ends_at)
        while pos < n:
            before = int(ends_at[pos - 1]) if pos else 0
            # the first message that takes the batch to the flush size ends this part
            k = int(np.searchsorted(ends_at, self.array_flush_bytes - self.batch_bytes + before))
            end = min(n, k + 1)
            self._seal()
            self.spans.append((buf, run.starts[pos:end], run.ends[pos:end]))
            self.idx_parts.append(np.arange(i0 + pos, i0 + end, dtype=np.int64))
            self.trec_parts.append(run.times[pos:end])
            self.batch_bytes += int(ends_at[end - 1]) - before
            self.messages += end - pos
            if self.batch_bytes >= self.array_flush_bytes:
                self.flush()
            pos = end

    def _seal(self) -> None:
        """Messages fed one by one become a span of their own (keeps the batch in order)."""
        if self.raws:
            self.spans.append(dec.joined_span(self.raws))
            self.idx_parts.append(np.array(self.raw_idx, dtype=np.int64))
            self.trec_parts.append(np.array(self.raw_trec, dtype=np.int64))
            self.raws, self.raw_idx, self.raw_trec = [], [], []

    def _invalid(self, i: int, t_rec: int, exc: Exception) -> str:
        return f"{self.where(i)} (record time {t_rec} ns): not a valid {self.msgtype}: {exc}"

    def _decode_arrays(self) -> dict[str, np.ndarray]:
        """Decode the batched event-array messages; checks geometry, counts empty messages."""
        self._seal()
        self.batch_idx = np.concatenate(self.idx_parts)
        self.batch_trec = np.concatenate(self.trec_parts)
        res = dec.decode_event_array_spans(self.spans, self.cdr)
        if res is None:  # some message off the fixed layout: parse one by one (names it)
            head, cols = self._decode_arrays_one_by_one()
            self.batch_hi = None
        else:
            head, cols = res.head, res.cols
            self.batch_hi = (res.max_x, res.max_y)
        if self.first_stamp_us is None:
            self.first_stamp_us = int(head[0, 0])
        counts = head[:, 3]
        self.batch_counts = counts
        self.empty_messages += int((counts == 0).sum())
        if not self.size_fixed:
            h, w = head[:, 1], head[:, 2]
            has = (w != 0) & (h != 0)
            if self.width == 0 and has.any():
                j = int(np.argmax(has))
                self.width, self.height = int(w[j]), int(h[j])
            bad = has & ((w != self.width) | (h != self.height))
            if bad.any():
                j = int(np.argmax(bad))
                self._geometry(int(w[j]), int(h[j]), int(self.batch_idx[j]))
        return cols

    def _decode_arrays_one_by_one(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        raws = [memoryview(buf)[s:e] for buf, starts, ends in self.spans
                for s, e in zip(starts.tolist(), ends.tolist(), strict=True)]
        head = np.zeros((len(raws), 4), dtype=np.int64)
        segments: list = []
        for j, raw in enumerate(raws):
            i = int(self.batch_idx[j])
            try:
                h = dec.parse_event_array(raw, self.cdr)
            except dec.DecodeError as exc:
                raise BagCorrupt(self._invalid(i, int(self.batch_trec[j]), exc)) from None
            self._geometry(h.width, h.height, i)
            head[j] = (h.stamp_us, h.height, h.width, h.count)
            segments.extend(dec.event_array_segments(raw, h, self.cdr))
        return head, dec.decode_event_array_batch(segments, self.cdr)

    def _check_encoding(self, h: dec.PacketHeader, i: int) -> None:
        if self.encoding is None:
            if h.encoding not in ("evt3", "mono", "libcaer_cmp"):
                raise BagUnsupported(f"{self.where(i)}: event encoding {h.encoding!r} is not supported "
                               "(supported: evt3, mono, libcaer_cmp)")
            if h.is_bigendian:
                raise BagUnsupported(f"{self.where(i)}: big-endian {h.encoding} payloads are not "
                               "supported")
            self.encoding = h.encoding
            if h.encoding == "evt3":
                self.evt3 = dec.Evt3Decoder()
            elif h.encoding == "libcaer_cmp":
                self.caer = dec.CaerCmpDecoder()
        elif h.encoding != self.encoding:
            raise BagCorrupt(f"{self.where(i)}: encoding changes from {self.encoding!r} to "
                           f"{h.encoding!r} within the topic")

    def _geometry(self, width: int, height: int, i: int) -> None:
        if self.size_fixed or width == 0 or height == 0:
            return
        if self.width == 0:
            self.width, self.height = int(width), int(height)
        elif (width, height) != (self.width, self.height):
            raise BagCorrupt(f"{self.where(i)}: sensor size changes from {self.width}x"
                           f"{self.height} to {width}x{height}")

    def _batch_where(self) -> str:
        if self.is_array:
            i0, r0, i1, r1 = (int(self.batch_idx[0]), int(self.batch_trec[0]),
                              int(self.batch_idx[-1]), int(self.batch_trec[-1]))
        else:
            (i0, r0, _), (i1, r1, _) = self.batch_msgs[0], self.batch_msgs[-1]
        return (f"{self.bag.path}: topic {self.topic}: messages {i0}..{i1} "
                f"(record time {r0}..{r1} ns)")

    def _row_where(self, row: int) -> str:
        """The message holding row ``row`` of the batch (exact for event arrays)."""
        if not self.is_array:
            return self._batch_where()
        if self._kept is not None:  # rows after the out-of-sensor filter
            row = int(self._kept[row])
        ends = np.cumsum(self.batch_counts)
        j = int(np.searchsorted(ends, row, side="right"))  # empty messages hold no row
        if j < len(ends):
            start = int(ends[j] - self.batch_counts[j])
            return (f"{self.where(int(self.batch_idx[j]))} (record time "
                    f"{int(self.batch_trec[j])} ns), event {row - start}")
        return self._batch_where()

    def flush(self) -> None:
        if not ((self.spans or self.raws) if self.is_array else self.batch_msgs):
            return
        trig = None
        if self.is_array:
            cols = self._decode_arrays()
        elif self.encoding == "mono":
            cols = dec.decode_mono_batch(self.batch, self.batch_bases)
        elif self.encoding == "libcaer_cmp":
            cols = self.caer.decode(self.batch, self.batch_bases)
        else:
            before = self.evt3.counters.copy()
            cols, trig = self.evt3.decode(self.batch)
            self._evt3_checks(before)
            if len(cols["t"]) or len(trig["t"]):
                first = cols["t"][0] if len(cols["t"]) else trig["t"][0]
                if self.opts["evt3_time_anchor"] == "header":
                    anchor = self.evt3.anchor_to(int(first), int(self.first_stamp_us))
                else:
                    anchor = 0
                cols["t"] += anchor
                trig["t"] += anchor
        self._kept = None
        cols = self._inside_sensor(cols)
        self.writer.add(cols, self._row_where)
        if trig is not None and len(trig["t"]):
            if self.triggers is None:
                self.triggers = SortedWriter(IngestLayout(self.out).triggers(self.name),
                                             TRIGGER_SCHEMA, what=f"{self.name} triggers",
                                             **self._trigger_common)
            self.triggers.add(trig, lambda _row: self._batch_where())
        self.batch, self.batch_bases, self.batch_msgs, self.batch_events = [], [], [], 0
        self.spans, self.idx_parts, self.trec_parts, self.batch_bytes = [], [], [], 0
        self.batch_hi = None

    def _evt3_checks(self, before: np.ndarray) -> None:
        delta = self.evt3.counters - before
        orphans = int(delta[dec.C_ORPHAN])
        if orphans and self.policies["evt3_orphans"] == "error":
            raise BagCorrupt(f"{self._batch_where()}: {orphans} evt3 events before the stream "
                           "has a time base, row or vector base (starts mid-packet)")
        unknown = int(delta[dec.C_UNKNOWN])
        if unknown and self.policies["evt3_unknown_words"] == "error":
            raise BagCorrupt(f"{self._batch_where()}: {unknown} evt3 words with undefined codes")
        for k, name in enumerate(dec.EVT3_COUNTERS):
            if delta[k]:
                self.repairs.first(self.name, self.topic, f"evt3_{name}", self._batch_where())

    def _inside_sensor(self, cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self.width == 0:
            return cols  # no geometry from messages or config: close() refuses the stream
        hi = self.batch_hi
        if hi is not None and hi[0] < self.width and hi[1] < self.height:
            return cols  # the decoder's maxima: nothing outside
        bad = (cols["x"] >= self.width) | (cols["y"] >= self.height)
        if not bad.any():
            return cols
        nbad = int(bad.sum())
        row = int(np.flatnonzero(bad)[0])
        where = self._row_where(row)
        if self.policies["out_of_sensor"] == "error":
            raise BagCorrupt(f"{where}: event at x={int(cols['x'][row])} y={int(cols['y'][row])} "
                           f"outside the {self.width}x{self.height} sensor ({nbad} in the batch)")
        self.repairs.add(self.name, self.topic, "out_of_sensor", self.policies["out_of_sensor"],
                         nbad, where)
        keep = ~bad
        self._kept = np.flatnonzero(keep)
        return {k: v[keep] for k, v in cols.items()}

    def close(self) -> dict:
        self.flush()
        stats = self.writer.close()
        if self.width == 0 and stats["count"]:
            raise BagIncomplete(f"{self.bag.path}: topic {self.topic}: messages carry no sensor "
                           f"size; set ingest.sensor_size.{self.name}")
        w = self.writer
        if w.late:
            self.repairs.add(self.name, self.topic, "late_events", self.policies["late_events"],
                             w.late, w.late_first)
        meta = {"width": self.width, "height": self.height, "count": stats["count"],
                "t0_us": stats["t0_us"], "t1_us": stats["t1_us"],
                "index_step_us": self.opts["index_step_us"], "topic": self.topic,
                "msgtype": self.msgtype, "encoding": self.encoding or "event_array"}
        write_json(IngestLayout(self.out).event_meta(self.name), meta)
        save_npy(IngestLayout(self.out).event_index(self.name), w.index())
        info = {"kind": "events", "topic": self.topic, "msgtype": self.msgtype,
                "encoding": meta["encoding"], "messages": self.messages,
                "empty_messages": self.empty_messages, "width": self.width,
                "height": self.height, "count": stats["count"], "t0_us": stats["t0_us"],
                "t1_us": stats["t1_us"], "reordered": stats["reordered"],
                "rate_ev_per_s": rate_hz(stats["count"], stats["t0_us"], stats["t1_us"])}
        if self.evt3 is not None:
            c = self.evt3.counters
            info["evt3"] = {name: int(c[k]) for k, name in enumerate(dec.EVT3_COUNTERS)}
            info["evt3"]["trailing_odd_bytes"] = self.evt3.trailing_bytes
            info["evt3"]["anchor_us"] = self.evt3.anchor_us
            info["evt3"]["time_anchor"] = self.opts["evt3_time_anchor"]
            orphans = int(c[dec.C_ORPHAN])
            if orphans:
                self.repairs.add(self.name, self.topic, "evt3_orphans", "drop", orphans,
                                 self.repairs.first_of(self.name, "evt3_orphan_events"))
            unknown = int(c[dec.C_UNKNOWN])
            if unknown:
                self.repairs.add(self.name, self.topic, "evt3_unknown_words", "skip", unknown,
                                 self.repairs.first_of(self.name, "evt3_unknown_words"))
        if self.caer is not None and self.caer.unknown_words:
            self.repairs.add(self.name, self.topic, "libcaer_unknown_words", "skip",
                             self.caer.unknown_words, None)
        if self.triggers is not None:
            ts = self.triggers.close()
            info["triggers"] = {"count": ts["count"], "t0_us": ts["t0_us"], "t1_us": ts["t1_us"]}
            if ts["late_dropped"]:
                self.repairs.add(self.name + "_trigger", self.topic, "late_events",
                                 self.policies["late_events"], ts["late_dropped"],
                                 ts["late_first_position"])
        return info


# ---------------------------------------------------------------------------------------------
# frames

def decode_image(msg: object, msgtype: str) -> np.ndarray:
    """An Image / CompressedImage message as an array: RGB (H,W,3), grey (H,W) or uint16 (H,W)."""
    if msgtype.endswith("CompressedImage"):
        data = np.asarray(msg.data, dtype=np.uint8)  # type: ignore[attr-defined]
        fmt = msg.format  # type: ignore[attr-defined]
        if "compressedDepth" in fmt:
            data = data[12:]  # compressed_depth_image_transport's config header
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"cannot decode compressed image (format {fmt!r})")
        if img.ndim == 3 and img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        elif img.ndim == 3 and img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
        return img
    enc = msg.encoding  # type: ignore[attr-defined]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)  # type: ignore[attr-defined]
    data = np.asarray(msg.data, dtype=np.uint8)  # type: ignore[attr-defined]
    layouts = {"rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4),
               "bgra8": (np.uint8, 4), "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1),
               "16UC1": (np.uint16, 1), "mono16": (np.uint16, 1)}
    if enc not in layouts:
        raise ValueError(f"image encoding {enc!r} is not supported ({', '.join(layouts)})")
    dtype, ch = layouts[enc]
    item = np.dtype(dtype).itemsize
    if step < w * ch * item or len(data) < step * h:
        raise ValueError(f"{len(data)} bytes with step {step} cannot hold {w}x{h} {enc}")
    rows = data[:step * h].reshape(h, step)[:, :w * ch * item]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")  # type: ignore[attr-defined]
    img = np.ascontiguousarray(rows).view(dt).reshape(h, w, ch).astype(dtype)
    if enc == "bgr8":
        img = img[:, :, ::-1]
    elif enc == "rgba8":
        img = img[:, :, :3]
    elif enc == "bgra8":
        img = img[:, :, 2::-1]
    return np.ascontiguousarray(img[:, :, 0] if ch == 1 else img)


class FrameHandler:
    def __init__(self, name: str, topic: str, msgtype: str, count: int, bag: Bag, out: Path,
                 opts: dict, repairs: Repairs) -> None:
        self.name, self.topic, self.msgtype, self.capacity = name, topic, msgtype, count
        self.bag, self.out, self.opts, self.repairs = bag, out, opts, repairs
        self.path = IngestLayout(out).frames(name)
        self.out_npy: NpyOut | None = None
        self.t: list[int] = []
        self.t_rec: list[int] = []

    def feed(self, raw: bytes, t_rec: int, i: int) -> None:
        where = f"{self.bag.path}: topic {self.topic}: message {i} (record time {t_rec} ns)"
        try:
            msg = self.bag.deserialize(raw, self.msgtype)
            img = decode_image(msg, self.msgtype)
        except Exception as exc:
            raise BagCorrupt(f"{where}: cannot read the image: {exc}") from None
        n = len(self.t)
        if self.out_npy is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.out_npy = NpyOut(self.path, img.dtype, (self.capacity, *img.shape))
        elif img.shape != self.out_npy.shape[1:] or img.dtype != self.out_npy.dtype:
            raise BagCorrupt(f"{where}: frame {img.shape} {img.dtype} differs from the first "
                           f"frame's {self.out_npy.shape[1:]} {self.out_npy.dtype}")
        if n >= self.capacity:
            raise BagCorrupt(f"{where}: more frames than the {self.capacity} the index lists")
        self.out_npy.write(n, img)
        self.t.append(_stamp_us(msg.header))  # type: ignore[attr-defined]
        self.t_rec.append(t_rec // 1000)

    def close(self) -> dict:
        n = len(self.t)
        if self.out_npy is not None:
            self.out_npy.close()
            shape = list(self.out_npy.shape[1:])
            dtype = str(self.out_npy.dtype)
            shrink_npy(self.path, n)
        else:
            shape, dtype = [], None
        t = np.asarray(self.t, dtype=np.int64)
        back = int((np.diff(t) < 0).sum()) if n > 1 else 0
        if back:
            pol = self.opts["policies"]["frame_stamps_backwards"]
            first = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
            where = f"{self.bag.path}: topic {self.topic}: frame {first}"
            if pol == "error":
                raise BagCorrupt(f"{where}: header stamp goes back in time ({back} frames)")
            self.repairs.add(self.name, self.topic, "frame_stamps_backwards", pol, back, where)
        order = np.argsort(t, kind="stable")
        table = arrow.table({"index": order, "t": t[order],
                             "t_record": np.asarray(self.t_rec, dtype=np.int64)[order]},
                            FRAME_SCHEMA)
        if n:
            pq.write_table(table, IngestLayout(self.out).frame_index(self.name),
                           **parquet_options(FRAME_SCHEMA, self.opts["zstd_level"]))
        return {"kind": "frames", "topic": self.topic, "msgtype": self.msgtype, "count": n,
                "shape": shape, "dtype": dtype,
                "t0_us": int(t.min()) if n else None, "t1_us": int(t.max()) if n else None,
                "rate_hz": rate_hz(n, int(t.min()) if n else None, int(t.max()) if n else None)}


# ---------------------------------------------------------------------------------------------
# IMU

IMU_FLUSH = 4096


def _imu_row(msg: object, t_rec: int) -> tuple:
    a, g = msg.linear_acceleration, msg.angular_velocity  # type: ignore[attr-defined]
    return (_stamp_us(msg.header), t_rec // 1000,  # type: ignore[attr-defined]
            g.x, g.y, g.z, a.x, a.y, a.z)


def _imu_cols(rows: list[tuple]) -> dict[str, np.ndarray]:
    arr = np.array(rows, dtype=np.float64) if rows else np.zeros((0, 8))
    ints = np.array([r[:2] for r in rows], dtype=np.int64).reshape(-1, 2)
    cols = {"t": ints[:, 0], "t_record": ints[:, 1]}
    for k, c in enumerate(("gx", "gy", "gz", "ax", "ay", "az")):
        cols[c] = np.ascontiguousarray(arr[:, 2 + k])
    return cols


class ImuHandler:
    """A unified sensor_msgs/Imu topic, sorted and written in chunks."""

    def __init__(self, name: str, topic: str, msgtype: str, bag: Bag, out: Path, opts: dict,
                 executor: cf.Executor, repairs: Repairs) -> None:
        self.name, self.topic, self.msgtype, self.bag = name, topic, msgtype, bag
        self.repairs, self.opts = repairs, opts
        self.rows: list[tuple] = []
        self.first_i = 0
        self.writer = SortedWriter(IngestLayout(out).imu(name), IMU_SCHEMA,
                                   window_us=opts["sort_window_us"],
                                   row_group_rows=opts["row_group_rows"],
                                   late_policy=opts["policies"]["late_events"],
                                   what=f"{name} IMU samples", executor=executor,
                                   zstd_level=opts["zstd_level"])

    def feed(self, raw: bytes, t_rec: int, i: int) -> None:
        if not self.rows:
            self.first_i = i
        self.rows.append(_imu_row(self.bag.deserialize(raw, self.msgtype), t_rec))
        if len(self.rows) >= IMU_FLUSH:
            self.flush(i)

    def flush(self, i: int | None = None) -> None:
        if self.rows:
            first = self.first_i
            self.writer.add(_imu_cols(self.rows),
                            lambda row: f"{self.bag.path}: topic {self.topic}: message "
                                        f"{first + row}")
            self.rows = []

    def close(self) -> dict:
        self.flush()
        s = self.writer.close()
        if s["late_dropped"]:
            self.repairs.add(self.name, self.topic, "late_samples",
                             self.opts["policies"]["late_events"], s["late_dropped"],
                             s["late_first_position"])
        return {"kind": "imu", "topic": self.topic, "count": s["count"], "t0_us": s["t0_us"],
                "t1_us": s["t1_us"], "reordered": s["reordered"],
                "rate_hz": rate_hz(s["count"], s["t0_us"], s["t1_us"])}


class SplitImuHandler:
    """Separate gyro and accel topics: accel linearly interpolated onto the gyro times.

    Both streams are held in memory until the end (a few hundred Hz: ~10 MB an hour).
    """

    def __init__(self, name: str, topics: dict[str, str], bag: Bag, out: Path, opts: dict,
                 repairs: Repairs) -> None:
        self.name, self.topics, self.bag, self.out = name, topics, bag, out
        self.opts, self.repairs = opts, repairs
        self.rows: dict[str, list[tuple]] = {"gyro": [], "accel": []}
        self.role = {t: r for r, t in topics.items()}

    def feed(self, topic: str, raw: bytes, t_rec: int) -> None:
        msg = self.bag.deserialize(raw, "sensor_msgs/msg/Imu")
        self.rows[self.role[topic]].append(_imu_row(msg, t_rec))

    def close(self) -> dict:
        g = _imu_cols(self.rows["gyro"])
        a = _imu_cols(self.rows["accel"])
        for cols in (g, a):
            order = np.argsort(cols["t"], kind="stable")
            for k in cols:
                cols[k] = cols[k][order]
        where = f"{self.bag.path}: topics {self.topics['gyro']} + {self.topics['accel']}"
        if len(a["t"]) == 0 or len(g["t"]) == 0:
            raise BagCorrupt(f"{where}: cannot merge split IMU, gyro has {len(g['t'])} and accel "
                           f"{len(a['t'])} samples")
        inside = (g["t"] >= a["t"][0]) & (g["t"] <= a["t"][-1])
        outside = int((~inside).sum())
        if outside:
            pol = self.opts["policies"]["imu_merge_outside"]
            if pol == "error":
                raise BagCorrupt(f"{where}: {outside} gyro samples outside the accel time span")
            self.repairs.add(self.name, self.topics["gyro"], "imu_merge_outside_accel", pol,
                             outside, where)
            g = {k: v[inside] for k, v in g.items()}
        tg = g["t"].astype(np.float64)
        ta = a["t"].astype(np.float64)
        for c in ("ax", "ay", "az"):
            g[c] = np.interp(tg, ta, a[c])
        table = arrow.table(g, IMU_SCHEMA)
        pq.write_table(table, IngestLayout(self.out).imu(self.name),
                       **parquet_options(IMU_SCHEMA, self.opts["zstd_level"]))
        n = len(g["t"])
        t0 = int(g["t"][0]) if n else None
        t1 = int(g["t"][-1]) if n else None
        return {"kind": "imu", "topics": dict(self.topics), "count": n, "t0_us": t0,
                "t1_us": t1, "accel_samples": len(a["t"]), "rate_hz": rate_hz(n, t0, t1),
                "merge": "accel linearly interpolated onto gyro times"}


# ---------------------------------------------------------------------------------------------
# camera_info and depth units

def camera_info_json(msg: object) -> dict:
    """CameraInfo (ROS 1 spells the matrices K, D; ROS 2 k, d) as the camera_info JSON."""
    m = msg
    k = getattr(m, "K", None)
    k = getattr(m, "k", None) if k is None else k
    d = getattr(m, "D", None)
    d = getattr(m, "d", None) if d is None else d
    return {"width": int(m.width), "height": int(m.height),  # type: ignore[attr-defined]
            "K": np.asarray(k, dtype=np.float64).reshape(3, 3).tolist(),
            "D": [float(v) for v in d],
            "distortion_model": str(m.distortion_model),  # type: ignore[attr-defined]
            "frame_id": str(m.header.frame_id)}  # type: ignore[attr-defined]


# ---------------------------------------------------------------------------------------------
# the run

def run_ingest(bag: Path, out_dir: Path, options: dict) -> dict:
    """Ingest one recording into ``out_dir`` (docs/ARCHITECTURE.md, "ingest"); returns the report.

    ``options`` is the validated ``config["ingest"]`` section (missing keys get the schema's
    defaults). The directory is built in a temporary sibling and renamed into place, so a
    failed run leaves nothing behind.
    """
    opts = default_options(options)
    out_dir = Path(out_dir)
    with open_bag(Path(bag)) as b, atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        report = _ingest(b, tmp, opts)
        write_json(IngestLayout(tmp).report, report)
    return report


def _ingest(b: Bag, out: Path, opts: dict) -> dict:
    topics = {t: info.msgtype for t, info in b.topics.items()}
    plan = plan_streams(topics, opts["topics"], str(b.path))
    resolve_ambiguous_streams(b, plan)
    _check_required(b, plan, opts)
    repairs = Repairs()
    # two writer threads: two cameras compress in parallel; each writer keeps its own order
    executor = cf.ThreadPoolExecutor(max_workers=2, thread_name_prefix="parquet")
    handlers: dict[str, object] = {}
    split: dict[str, SplitImuHandler] = {}
    infos: dict[str, object] = {}
    depth_units: dict[str, float] = {}
    try:
        for name, topic in plan.events.items():
            handlers[topic] = EventHandler(name, topic, topics[topic], b, out, opts, executor,
                                           repairs)
        for name, topic in plan.frames.items():
            handlers[topic] = FrameHandler(name, topic, topics[topic], b.topics[topic].count,
                                           b, out, opts, repairs)
        for name, topic in plan.imu.items():
            handlers[topic] = ImuHandler(name, topic, topics[topic], b, out, opts, executor,
                                         repairs)
        for name, pair in plan.imu_split.items():
            h = SplitImuHandler(name, pair, b, out, opts, repairs)
            IngestLayout(out).imu_dir.mkdir(parents=True, exist_ok=True)
            for t in pair.values():
                split[t] = h
        info_topics = {t: n for n, t in plan.camera_info.items()}
        unit_topics = {t: n for n, t in plan.depth_units.items()}
        wanted = set(handlers) | set(split) | set(info_topics) | set(unit_topics)
        per_topic = _read(b, wanted, handlers, split, info_topics, unit_topics, infos,
                          depth_units, opts, repairs)
        streams: dict[str, dict] = {"events": {}, "frames": {}, "imu": {}, "camera_info": {}}
        for h in handlers.values():
            info = h.close()  # type: ignore[attr-defined]
            streams[info["kind"]][h.name] = info  # type: ignore[attr-defined]
        for h in dict.fromkeys(split.values()):
            streams["imu"][h.name] = h.close()
    finally:
        executor.shutdown(wait=True)
    _check_empty(b, plan, streams, opts, repairs)
    for name, info in infos.items():
        if name in plan.depth_units or name == "d435i_depth":
            info["depth_scale_m"] = depth_units.get(name, opts["depth_scale_m"])
        write_json(IngestLayout(out).camera_info(name), info)
        streams["camera_info"][name] = {"topic": plan.camera_info[name],
                                        "width": info["width"], "height": info["height"]}
    from mmid.ingest.report import build_report

    return build_report(b, plan, per_topic, streams, repairs, opts)


def _read(b: Bag, wanted: set[str], handlers: dict, split: dict, info_topics: dict,
          unit_topics: dict, infos: dict, depth_units: dict, opts: dict,
          repairs: Repairs) -> dict:
    # per topic: [messages, duplicates, first record ns, last record ns] (a list: hot loop)
    counts = {t: [0, 0, None, None] for t in wanted}
    recent = {t: RecentMessages() for t in wanted}
    total = sum(b.topics[t].count for t in wanted)
    progress = Progress(f"ingest {b.path.name}", total=total, logger=log)
    dup_policy = opts["policies"]["duplicates"]
    since = [0]

    def one(topic: str, t_rec: int, raw: bytes | memoryview) -> None:
        pt = counts[topic]
        i = pt[0]
        pt[0] = i + 1
        if pt[2] is None:
            pt[2] = t_rec
        pt[3] = t_rec
        since[0] += 1
        if since[0] == 256:
            progress.update(since[0])
            since[0] = 0
        if recent[topic].seen(raw):
            where = f"{b.path}: topic {topic}: message {i} (record time {t_rec} ns)"
            if dup_policy == "error":
                raise BagCorrupt(f"{where}: duplicate of a recent message on the topic")
            pt[1] += 1
            name = _stream_of(topic, handlers, split, info_topics, unit_topics)
            repairs.add(name, topic, "duplicate_messages", dup_policy, 1, where)
            return
        h = handlers.get(topic)
        if h is not None:
            h.feed(raw, t_rec, i)
        elif topic in split:
            split[topic].feed(topic, raw, t_rec)
        elif topic in info_topics:
            name = info_topics[topic]
            if name not in infos:
                infos[name] = camera_info_json(b.deserialize(raw, b.topics[topic].msgtype))
        elif topic in unit_topics:
            msg = b.deserialize(raw, b.topics[topic].msgtype)
            depth_units.setdefault(unit_topics[topic], float(f"{float(msg.data):.7g}"))

    if b.has_runs:
        # ROS 1: event-array runs go to their handler whole (nothing per message in Python)
        # when none of their messages repeats a recent one; anything else message by message,
        # in the same order, so results and errors are those of the one-by-one loop
        for run in b.message_runs(wanted):
            topic = run.topic
            h = handlers.get(topic)
            n = len(run.times)
            if (n >= RUN_MIN and getattr(h, "takes_runs", False)
                    and recent[topic].take_run(run)):
                pt = counts[topic]
                i0 = pt[0]
                pt[0] = i0 + n
                if pt[2] is None:
                    pt[2] = int(run.times[0])
                pt[3] = int(run.times[-1])
                progress.update(n)
                h.feed_run(run, i0)  # type: ignore[union-attr]
            else:
                for j in range(n):
                    one(topic, int(run.times[j]), run.raw(j))
    else:
        for topic, t_rec, raw in b.messages(wanted):
            one(topic, t_rec, raw)
    progress.update(since[0])
    per_topic = {t: {"messages": c[0], "duplicates": c[1], "t_record_first_ns": c[2],
                     "t_record_last_ns": c[3]} for t, c in counts.items()}
    progress.close()
    return per_topic


def _stream_of(topic: str, handlers: dict, split: dict, info_topics: dict,
               unit_topics: dict) -> str:
    if topic in handlers:
        return handlers[topic].name
    if topic in split:
        return split[topic].name
    return info_topics.get(topic) or unit_topics.get(topic) or topic


class RecentMessages:
    """The last messages of one topic, to recognise a byte-identical re-sent message.

    Holds at most DUPLICATE_MEMORY messages and DUPLICATE_BYTES bytes (always the last one),
    so big frames are compared with the previous frame only.
    """

    def __init__(self) -> None:
        self.by_key: dict[tuple, bytes] = {}  # insertion ordered: oldest first
        self.held = 0

    @staticmethod
    def _key(raw: bytes | memoryview) -> tuple:
        # a cheap key (size and the first/last bytes); full bytes compared on a key match only
        n = len(raw)
        if n <= 256:  # small: the bytes are the key
            return (n, bytes(raw))
        return (n, bytes(raw[:64]), bytes(raw[-64:]))

    def seen(self, raw: bytes | memoryview) -> bool:
        n = len(raw)
        key = self._key(raw)
        by_key = self.by_key
        prev = by_key.get(key)
        if prev is not None:
            if n <= 256 or prev == raw:
                return True
            del by_key[key]  # same key, other bytes: the newer message replaces it
            self.held -= n
        by_key[key] = raw
        self.held += n
        while len(by_key) > 1 and (len(by_key) > DUPLICATE_MEMORY
                                   or self.held > DUPLICATE_BYTES):
            old = next(iter(by_key))
            del by_key[old]
            self.held -= old[0]
        return False

    def take_run(self, run: MessageRun) -> bool:
        """True when no message of ``run`` has the key of a message held before it, so none
        is a duplicate; the run's messages are then held as seen() one by one would leave
        them. False (nothing changed): the caller checks the run message by message.

        The messages held before message j are among the DUPLICATE_MEMORY messages before
        it, so j is compared with those: the keys held now for the run's first ones, a
        compiled hash of the keys within the run (a hash match only sends the run down the
        exact path).
        """
        n = len(run.times)
        if _repeats_within(np.frombuffer(run.data, dtype=np.uint8), run.starts, run.ends,
                           DUPLICATE_MEMORY):
            return False
        sizes = {k[0] for k in self.by_key}  # a key starts with the size: most runs stop here
        for j in range(min(n, DUPLICATE_MEMORY)):
            if int(run.ends[j] - run.starts[j]) in sizes and self._key(run.raw(j)) in self.by_key:
                return False
        if n >= DUPLICATE_MEMORY:  # what is held then comes from the run alone
            self.by_key.clear()
            self.held = 0
        for j in range(max(0, n - DUPLICATE_MEMORY), n):
            self.seen(run.raw(j))
        return True


@numba.njit(cache=True, nogil=True)
def _repeats_within(buf, starts, ends, window):  # pragma: no cover
    """Whether two messages at most ``window`` apart have the same hash of (size, first 16
    and last 16 bytes): a function of RecentMessages' key (size, first and last 64 bytes),
    so equal keys always match; a match of different keys only costs the exact path."""
    n = starts.shape[0]
    h = np.empty(n, dtype=np.uint64)
    for j in range(n):
        a = starts[j]
        e = ends[j]
        size = e - a
        v = np.uint64(size) * np.uint64(0x9E3779B97F4A7C15)
        k = min(size, 16)
        for q in range(k):
            v = v * np.uint64(31) + np.uint64(buf[a + q]) + (np.uint64(buf[e - k + q]) << 8)
        h[j] = v
        for q in range(max(0, j - window), j):
            if h[q] == v:
                return True
    return False


def resolve_ambiguous_streams(b: Bag, plan: Plan) -> None:
    """Name streams on a topic several drivers share after their first message's encoding
    and sensor size (libcaer_driver's DAVIS and metavision_driver's EVK4 both publish
    /event_camera/events)."""
    seen: dict[str, str | None] = {}
    for topic in plan.events.values():
        if topic not in AMBIGUOUS_EVENT_TOPICS or b.topics[topic].msgtype in EVENT_ARRAY_TYPES:
            continue
        it = b.messages({topic})
        try:
            _, _, raw = next(it)
            h = dec.parse_packet(raw, b.ros2)
            seen[topic] = camera_of_packets(h.encoding, h.width, h.height)
        except (StopIteration, dec.DecodeError):
            seen[topic] = None  # no message, or a bad one the run itself reports
        finally:
            it.close()
    for change in resolve_ambiguous(plan, seen):
        log.info("%s: stream renamed after its messages, %s", b.path, change)


def _check_required(b: Bag, plan: Plan, opts: dict) -> None:
    have = set(plan.events) | set(plan.frames) | set(plan.imu) | set(plan.imu_split)
    for stream in opts["required_streams"]:
        if stream in have:
            continue
        tried = []
        for kind in ("events", "frames", "imu", "imu_split"):
            for cand in (opts["topics"].get(kind) or {}).get(stream, []) or []:
                tried.append(" + ".join(cand.values()) if isinstance(cand, dict) else cand)
        raise BagIncomplete(f"{b.path}: required stream {stream!r} missing: none of its topics "
                       f"({', '.join(tried) or 'none configured'}) is in the bag")


def _check_empty(b: Bag, plan: Plan, streams: dict, opts: dict, repairs: Repairs) -> None:
    for kind in ("events", "frames", "imu"):
        for name, info in streams[kind].items():
            if info["count"]:
                continue
            topic = info.get("topic") or info.get("topics")
            what = "no events" if kind == "events" else "no samples"
            msg = f"{b.path}: topic {topic}: stream {name!r} is empty ({what})"
            if name in opts["required_streams"] or opts["policies"]["empty_topic"] == "error":
                raise BagIncomplete(msg)
            repairs.add(name, str(topic), "empty_topic", "warn", 1, msg)
            log.warning(msg)
