"""Frame streams: image messages to ``frames/{stream}.npy`` (or, recorded compressed, to
``frames/recorded/{stream}.parquet``) and their stamp table, and the camera_info kept beside
them.

A frame is decoded (``mmid.formats.images``) as it arrives; a raw stream's frames are written
in arrival order into a ``.npy`` sized from the topic's message count. A frame that does not
decode (a corrupt JPEG, a truncated PNG, a short raw image) or that repeats an earlier frame's
header stamp is never stored: skipped and counted by policy (``undecodable``,
``duplicate_stamps``), or the ingest refused. The stamp faults of what arrived
(``mmid.ingest.faults``) are counted per stream.

A compressed stream's frames are kept as recorded: each stored frame's message ``format`` and
``data``, bytes untouched, in ``frames/recorded/{stream}.parquet`` (row groups written as they
fill, so memory stays flat in the recording's length). Later stages read them decoded through
``mmid.formats.frame_rows`` and export releases the table itself: a JPEG is a tenth of its
pixels, and it is the recording itself. Decoding here still checks every frame (and the
undecodable policy applies); the decoded stack is written too only with
``keep_decoded_frames``.

Compressed frames (JPEG, PNG, RVL) are decoded on a thread pool, up to DECODE_AHEAD of them
ahead of the one being stored (OpenCV lets go of the GIL while it decodes), so decoding
overlaps reading the bag; they are stored one by one in arrival order, as they arrived, so
the results, the counts and the errors are those of decoding each as it comes.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mmid.errors import BagCorrupt
from mmid.formats import arrow
from mmid.formats.images import ImageDecodeError, decode_image, layout_of
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.npy import NpyOut
from mmid.formats.release_layout import RECORDED_FRAME_SCHEMA
from mmid.ingest.bagio import Bag
from mmid.ingest.faults import StampLog, apply_policies, stamp_faults
from mmid.ingest.report import Repairs, rate_hz
from mmid.ingest.store import FRAME_SCHEMA, parquet_options, shrink_npy

DEPTH_STREAMS = ("d435i_depth", "d435i_aligned_depth")
DECODE_AHEAD = 8
RECORDED_ROW_GROUP = 32  # frames a row group of the recorded table (~10 MB of native JPEGs)


class RecordedFrames:
    """A compressed stream's stored frames as their messages' bytes, streamed to ``path``."""

    def __init__(self, path: Path) -> None:
        self.path, self.writer = path, None
        self.rows: dict[str, list] = {"index": [], "format": [], "data": []}
        self.count = 0
        self.formats: set[str] = set()

    def append(self, index: int, fmt: str, data: bytes) -> None:
        self.rows["index"].append(index)
        self.rows["format"].append(fmt)
        self.rows["data"].append(data)
        self.formats.add(fmt)
        if len(self.rows["index"]) >= RECORDED_ROW_GROUP:
            self._flush()

    def _flush(self) -> None:
        if not self.rows["index"]:
            return
        table = pa.table({"index": pa.array(self.rows["index"], pa.int64()),
                          "format": pa.array(self.rows["format"], pa.string()),
                          "data": pa.array(self.rows["data"], pa.binary())},
                         schema=RECORDED_FRAME_SCHEMA)
        if self.writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # JPEG and PNG bytes do not compress again: stored, which reads fastest
            self.writer = pq.ParquetWriter(self.path, RECORDED_FRAME_SCHEMA, compression="none",
                                           use_dictionary=["format"])
        self.writer.write_table(table)
        self.count += table.num_rows
        self.rows = {"index": [], "format": [], "data": []}

    def close(self) -> dict | None:
        """Finish the table; its description, or None where no frame was stored."""
        self._flush()
        if self.writer is None:
            return None
        self.writer.close()
        return {"count": self.count, "formats": sorted(self.formats)}


def stamp_us(header: object) -> int:
    st = header.stamp  # type: ignore[attr-defined]
    return int(st.sec) * 1_000_000 + int(st.nanosec) // 1000


class FrameHandler:
    def __init__(self, name: str, topic: str, msgtype: str, count: int, bag: Bag, out: Path,
                 opts: dict, repairs: Repairs, decoder: cf.Executor | None = None) -> None:
        self.name, self.topic, self.msgtype, self.capacity = name, topic, msgtype, count
        self.bag, self.out, self.opts, self.repairs = bag, out, opts, repairs
        self.policies = opts["policies"]
        self.path = IngestLayout(out).frames(name)
        self.out_npy: NpyOut | None = None
        self.frame: tuple[tuple[int, ...], np.dtype] | None = None  # the first frame's
        self.t: list[int] = []
        self.t_rec: list[int] = []
        # every message that arrived with a readable stamp: for the fault checks
        self.seen = StampLog()
        self.stamps: set[int] = set()
        self.layout: str | None = None
        self.depth_scale_m = float(opts["depth_scale_m"])
        # raw layouts are a copy: decoded where they arrive
        compressed = msgtype.endswith("CompressedImage")
        self.decoder = decoder if compressed else None
        self.recorded = (RecordedFrames(IngestLayout(out).recorded_frames(name)) if compressed
                         else None)
        # a compressed stream's frames are read back decoded from the recorded table
        # (mmid.formats.frame_rows): the decoded stack only where asked for
        self.stack = not compressed or bool(opts["keep_decoded_frames"])
        self.pending: collections.deque = collections.deque()

    def where(self, i: int, t_rec: int) -> str:
        return f"{self.bag.path}: topic {self.topic}: message {i} (record time {t_rec} ns)"

    def _skip(self, kind: str, policy: str, where: str, what: str) -> None:
        if self.policies[policy] == "error":
            raise BagCorrupt(f"{where}: {what}")
        self.repairs.add(self.name, self.topic, kind, self.policies[policy], 1, where)

    def feed(self, raw: bytes, t_rec: int, i: int) -> None:
        where = self.where(i, t_rec)
        try:
            msg = self.bag.deserialize(raw, self.msgtype)
            stamp = stamp_us(msg.header)  # type: ignore[attr-defined]
        except Exception as exc:  # a message cut short or damaged: rosbags raises many kinds
            self._skip("undecodable_messages", "undecodable", where,
                       f"not a valid {self.msgtype}: {type(exc).__name__}: {exc}")
            return
        self.seen.add(stamp, t_rec // 1000, i)
        if self.layout is None:
            self.layout = layout_of(self.msgtype, msg)
        as_recorded = ((str(msg.format), bytes(msg.data))  # type: ignore[attr-defined]
                       if self.recorded is not None else None)
        if self.decoder is None:
            self._store(self._decode(msg), stamp, t_rec, where, as_recorded)
            return
        self.pending.append((self.decoder.submit(self._decode, msg), stamp, t_rec, where,
                             as_recorded))
        while len(self.pending) > DECODE_AHEAD:
            self._store_next()

    def _decode(self, msg: object) -> np.ndarray | ImageDecodeError:
        try:
            return decode_image(msg, self.msgtype, self.depth_scale_m)
        except ImageDecodeError as exc:
            return exc

    def _store_next(self) -> None:
        future, stamp, t_rec, where, as_recorded = self.pending.popleft()
        self._store(future.result(), stamp, t_rec, where, as_recorded)

    def _store(self, img: np.ndarray | ImageDecodeError, stamp: int, t_rec: int,
               where: str, as_recorded: tuple[str, bytes] | None = None) -> None:
        """A decoded frame into the stack (in arrival order), or skipped by its policy."""
        if isinstance(img, ImageDecodeError):
            self._skip("undecodable_messages", "undecodable", where,
                       f"cannot read the image: {img}")
            return
        n = len(self.t)
        if self.frame is None:
            self.frame = (img.shape, img.dtype)
            if self.stack:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self.out_npy = NpyOut(self.path, img.dtype, (self.capacity, *img.shape))
        elif img.shape != self.frame[0] or img.dtype != self.frame[1]:
            raise BagCorrupt(f"{where}: frame {img.shape} {img.dtype} differs from the first "
                             f"frame's {self.frame[0]} {self.frame[1]}")
        if stamp in self.stamps:
            self._skip("duplicate_stamps", "duplicate_stamps", where,
                       f"header stamp {stamp} µs repeats an earlier frame's")
            return
        if n >= self.capacity:
            raise BagCorrupt(f"{where}: more frames than the {self.capacity} the index lists")
        self.stamps.add(stamp)
        if self.out_npy is not None:
            self.out_npy.write(n, img)
        if self.recorded is not None and as_recorded is not None:
            self.recorded.append(n, *as_recorded)
        self.t.append(stamp)
        self.t_rec.append(t_rec // 1000)

    def close(self) -> dict:
        while self.pending:
            self._store_next()
        n = len(self.t)
        if self.out_npy is not None:
            self.out_npy.close()
            shrink_npy(self.path, n)
        shape, dtype = ([list(self.frame[0]), str(self.frame[1])] if self.frame is not None
                        else [[], None])
        t = np.asarray(self.t, dtype=np.int64)
        back = int((np.diff(t) < 0).sum()) if n > 1 else 0
        if back:
            pol = self.policies["frame_stamps_backwards"]
            first = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
            where = f"{self.bag.path}: topic {self.topic}: frame {first}"
            if pol == "error":
                raise BagCorrupt(f"{where}: header stamp goes back in time ({back} frames)")
            self.repairs.add(self.name, self.topic, "frame_stamps_backwards", pol, back, where)
        checks = self.opts["stream_checks"]
        faults = stamp_faults(*self.seen.columns()[:2],
                              checks["gap_periods"], checks["record_bound_us"],
                              checks["clock_jump_us"])
        apply_policies(self.name, self.topic, faults, self._fault_where, self.opts,
                       self.repairs, handled=("duplicate_stamps",))
        order = np.argsort(t, kind="stable")
        table = arrow.table({"index": order, "t": t[order],
                             "t_record": np.asarray(self.t_rec, dtype=np.int64)[order]},
                            FRAME_SCHEMA)
        if n:
            IngestLayout(self.out).frames_dir.mkdir(parents=True, exist_ok=True)
            pq.write_table(table, IngestLayout(self.out).frame_index(self.name),
                           **parquet_options(FRAME_SCHEMA, self.opts["zstd_level"]))
        info = {"kind": "frames", "topic": self.topic, "msgtype": self.msgtype, "count": n,
                "shape": shape, "dtype": dtype, "layout": self.layout,
                "t0_us": int(t.min()) if n else None, "t1_us": int(t.max()) if n else None,
                "rate_hz": rate_hz(n, int(t.min()) if n else None, int(t.max()) if n else None),
                "faults": faults}
        recorded = self.recorded.close() if self.recorded is not None else None
        if recorded is not None:
            info["recorded"] = recorded
        if self.layout and "32FC1" in self.layout:
            info["depth_scale_m"] = self.depth_scale_m  # metres converted to counts of it
        return info

    def _fault_where(self, k: int) -> str:
        return self.where(self.seen.index[k], self.seen.rec[k] * 1000)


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
