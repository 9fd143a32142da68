"""Event streams: messages of an event camera decoded in batches, filtered, sorted, written.

Raw messages are batched (event arrays as whole messages, or runs of a ROS 1 chunk's
messages; packets as their payloads), decoded by ``mmid.ingest.decoders`` and handed to the
sorting Parquet writer (``mmid.ingest.store.SortedWriter``); events outside the sensor are
dropped and counted by policy. The messages' header stamps and record times are kept for the
stream's fault checks (``mmid.ingest.faults``: clock jumps, stamps far from their record time).
"""

from __future__ import annotations

import concurrent.futures as cf
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import BagCorrupt, BagIncomplete, BagUnsupported
from mmid.formats import arrow
from mmid.formats.files import write_json
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.rosmsgs import EVENT_ARRAY_TYPES
from mmid.ingest import decoders as dec
from mmid.ingest.bagio import Bag, MessageRun
from mmid.ingest.faults import StampLog, apply_policies, stamp_faults
from mmid.ingest.report import Repairs, rate_hz
from mmid.ingest.store import (
    EVENT_SCHEMA,
    PACKET_SCHEMA,
    TRIGGER_SCHEMA,
    SortedWriter,
    parquet_options,
    save_npy,
)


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
        # header stamps, record times (µs) and indices of the messages, for the fault checks
        self.stamp_parts: list[np.ndarray] = []
        self.packet_stamps = StampLog()
        # per message with events: its last event's time (camera clock) and its record time,
        # both µs (sync's record-time route: mmid.sync.record_times)
        self.pkt_last: list[np.ndarray] = []
        self.pkt_record: list[np.ndarray] = []
        self.pkt_known = True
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
        self.packet_stamps.add(h.stamp_us, t_rec // 1000, i)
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
        self.stamp_parts.append(np.stack([head[:, 0], self.batch_trec // 1000, self.batch_idx]))
        counts = head[:, 3]
        self.batch_counts = counts
        self._packets_of(cols["t"], counts, self.batch_trec)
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
            self._packets_of(cols["t"], np.array([len(b) // 8 for b in self.batch]),
                             self._batch_records())
        elif self.encoding == "libcaer_cmp":
            cols = self.caer.decode(self.batch, self.batch_bases)
            self.pkt_known = False  # its decoder does not tell where a packet's events end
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
            self._packets_of(cols["t"], np.diff(self.evt3.packet_events, prepend=0),
                             self._batch_records())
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

    def _batch_records(self) -> np.ndarray:
        return np.array([m[1] for m in self.batch_msgs], dtype=np.int64)

    def _packets_of(self, t: np.ndarray, counts: np.ndarray, record_ns: np.ndarray) -> None:
        """Each message's last event (``counts`` events a message, in ``t``'s order)."""
        counts = np.asarray(counts, dtype=np.int64)
        has = counts > 0
        if not has.any():
            return
        last = np.cumsum(counts)[has] - 1
        self.pkt_last.append(np.asarray(t)[last].astype(np.int64))
        self.pkt_record.append(np.asarray(record_ns, dtype=np.int64)[has] // 1000)

    def _write_packets(self) -> None:
        if not (self.pkt_known and self.pkt_last):
            return
        table = arrow.table({"t_last": np.concatenate(self.pkt_last),
                             "t_record": np.concatenate(self.pkt_record)}, PACKET_SCHEMA)
        pq.write_table(table, IngestLayout(self.out).event_packets(self.name),
                       **parquet_options(PACKET_SCHEMA, self.opts["zstd_level"]))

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
        self._write_packets()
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
        info["faults"] = self._faults()
        if self.triggers is not None:
            ts = self.triggers.close()
            info["triggers"] = {"count": ts["count"], "t0_us": ts["t0_us"], "t1_us": ts["t1_us"]}
            if ts["late_dropped"]:
                self.repairs.add(self.name + "_trigger", self.topic, "late_events",
                                 self.policies["late_events"], ts["late_dropped"],
                                 ts["late_first_position"])
        return info



    def _faults(self) -> dict:
        """Clock jumps and stamps far from their record time among the messages' header
        stamps (no gap check: an event stream's messages come as the scene moves)."""
        arr = np.concatenate([*self.stamp_parts, self.packet_stamps.columns()], axis=1)
        checks = self.opts["stream_checks"]
        faults = stamp_faults(arr[0], arr[1], None, checks["record_bound_us"],
                              checks["clock_jump_us"])
        # event messages may share a stamp (a packet's first event time): not a fault here
        apply_policies(self.name, self.topic, faults,
                       lambda k: f"{self.where(int(arr[2, k]))} (record time "
                                 f"{int(arr[1, k]) * 1000} ns)",
                       self.opts, self.repairs, handled=("duplicate_stamps",))
        return faults
