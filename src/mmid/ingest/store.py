"""Writers of the ingest outputs: time-sorted zstd Parquet with a time index; .npy helpers.

``SortedWriter`` takes nearly sorted rows in arrival order and writes them sorted by ``t``
with a bounded reorder window: once a row group's worth is held, the rows the newest time
seen is at least ``window_us`` past are released in stable order (ties keep arrival order).
So any row up to ``window_us`` older than the newest is always put in place. A row that
arrives older than rows already released is *late*: dropped and counted, or an error, by
policy.
Memory is bounded by the window and the row-group size, not by the recording's length.
Parquet encoding and compression run on writer threads shared by all writers of a run
(they release the GIL), so decoding and compression overlap: each row group is encoded on
its own as a one-row-group file in memory, several at a time, and appended in order to the
output by ``pqjoin.JoinedParquetFile``. Tables of integer columns (events, triggers) are
encoded by ``pqint`` (delta-binary-packed pages, zstd), at half pyarrow's CPU; the
others (IMU) by pyarrow.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import io
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mmid.errors import BagCorrupt, BagError
from mmid.formats import arrow, pqint
from mmid.formats.pqjoin import JoinedParquetFile

# Decoded columns never hold nulls; required (non-nullable) fields spare the writer the
# definition levels, which cost a third of its time.
EVENT_SCHEMA = pa.schema([pa.field(k, ty, nullable=False) for k, ty in
                          (("t", pa.int64()), ("x", pa.uint16()), ("y", pa.uint16()),
                           ("p", pa.uint8()))])
TRIGGER_SCHEMA = pa.schema([pa.field(k, ty, nullable=False) for k, ty in
                            (("t", pa.int64()), ("p", pa.uint8()), ("id", pa.uint8()))])
IMU_SCHEMA = pa.schema([("t", pa.int64()), ("t_record", pa.int64())]
                       + [(c, pa.float64()) for c in ("gx", "gy", "gz", "ax", "ay", "az")])
FRAME_SCHEMA = pa.schema([("index", pa.int64()), ("t", pa.int64()), ("t_record", pa.int64())])
PACKET_SCHEMA = pa.schema([("t_last", pa.int64()), ("t_record", pa.int64())])


def parquet_options(schema: pa.Schema, zstd_level: int = 1) -> dict:
    """Writer settings: zstd (level 1 unless told), no dictionaries (times are unique),
    delta-coded times, statistics on ``t`` only."""
    # (pyarrow's settings: IMU tables, and the empty file of a stream without rows; event
    # tables are encoded by pqint) byte-stream-split small integer columns: faster to write
    # and smaller than plain
    enc = {f.name: "DELTA_BINARY_PACKED" if f.name in ("t", "t_record", "t_last")
           else "BYTE_STREAM_SPLIT"
           for f in schema if pa.types.is_integer(f.type)}
    # 64k-row write batches: the writer's per-batch overhead is ~10% at the default 1024
    return {"compression": "zstd", "compression_level": zstd_level, "use_dictionary": False,
            "column_encoding": enc, "write_statistics": ["t"], "write_batch_size": 65536}


def encode_row_group(table: pa.Table, options: dict) -> pa.Buffer:
    """``table`` as a one-row-group Parquet file in memory (runs on a writer thread)."""
    sink = pa.BufferOutputStream()
    with pq.ParquetWriter(sink, table.schema, **options) as w:
        w.write_table(table, row_group_size=len(table))
    return sink.getvalue()


# row groups of one file being encoded at once: one per core of the 2-core target, so a
# single camera's writer keeps both busy while the reader runs alongside
IN_FLIGHT = 2

_INT64_MIN = np.iinfo(np.int64).min


@numba.njit(cache=True, nogil=True)
def _scan_times(t, released, prev_max):  # pragma: no cover
    """One pass over new times: late rows (older than ``released``: count, first, oldest) and,
    among the rest, rows older than the running maximum (from ``prev_max``) and that maximum."""
    nlate = 0
    first_late = -1
    min_late = released
    reordered = 0
    run = prev_max
    for i in range(t.shape[0]):
        v = t[i]
        if v < released:
            if nlate == 0:
                first_late = i
            nlate += 1
            min_late = min(min_late, v)
        elif v < run:
            reordered += 1
        else:
            run = v
    return nlate, first_late, min_late, reordered, run


class SortedWriter:
    """Sort-and-write one table (events, triggers or IMU), optionally with a time index."""

    def __init__(self, path: Path, schema: pa.Schema, *, window_us: int, row_group_rows: int,
                 late_policy: str, what: str, executor: cf.Executor,
                 index_step_us: int | None = None, zstd_level: int = 1) -> None:
        self.path, self.schema, self.what = path, schema, what
        self.window_us, self.rg_rows, self.late_policy = window_us, row_group_rows, late_policy
        self.index_step_us = index_step_us
        self.options = parquet_options(schema, zstd_level)
        self.zstd_level = zstd_level
        self.int_columns = pqint.supports(schema)
        self.executor = executor
        self.names = schema.names
        self.pending: list[dict[str, np.ndarray]] = []
        self.pending_rows = 0
        self.max_t: int | None = None
        self.released_t: int | None = None  # newest time already released
        self.out: list[dict[str, np.ndarray]] = []  # released, not yet written
        self.out_rows = 0
        self.count = 0
        self.late = 0
        self.late_first: str | None = None
        self.reordered = 0  # rows that arrived before an older row (sorted in the window)
        self.in_order = True  # pending rows, chunk after chunk, are sorted
        self.t0: int | None = None
        self.t1: int | None = None
        self.index_parts: list[np.ndarray] = []
        self.next_k = 0
        self.writer: JoinedParquetFile | None = None
        self.futures: collections.deque[cf.Future] = collections.deque()
        path.parent.mkdir(parents=True, exist_ok=True)

    # -- input
    def add(self, cols: dict[str, np.ndarray], where: Callable[[int], str]) -> None:
        """Append rows in arrival order; ``where(row)`` names the message a row came from."""
        t = cols["t"]
        if len(t) == 0:
            return
        released = self.released_t if self.released_t is not None else _INT64_MIN
        prev_max = self.max_t if self.max_t is not None else _INT64_MIN
        nlate, first_late, min_late, reordered, max_t = _scan_times(t, released, prev_max)
        if nlate:
            position = where(int(first_late))
            if self.late_policy == "error":
                raise BagCorrupt(f"{position}: {nlate} {self.what} go back in time "
                               f"beyond the {self.window_us} µs reorder window (to "
                               f"{int(min_late)} µs, already written up to "
                               f"{self.released_t} µs)")
            self.late += int(nlate)
            self.late_first = self.late_first or position
            keep = t >= released
            cols = {k: v[keep] for k, v in cols.items()}
            if len(cols["t"]) == 0:
                return
        # rows older than a row that arrived before them (the sort puts them in place)
        self.reordered += int(reordered)
        self.in_order = self.in_order and reordered == 0
        self.max_t = int(max_t)
        self.pending.append(cols)
        self.pending_rows += len(cols["t"])
        if self.pending_rows >= self.rg_rows:
            self._release(final=False)

    def _release(self, final: bool) -> None:
        if not self.pending:
            return
        if not self.in_order:
            cols = (self.pending[0] if len(self.pending) == 1 else
                    {k: np.concatenate([c[k] for c in self.pending]) for k in self.names})
            # timsort: runs of already sorted messages are merged, not re-sorted
            order = np.argsort(cols["t"], kind="stable")
            self.pending = [{k: v[order] for k, v in cols.items()}]
            self.in_order = True
        # pending now reads sorted chunk after chunk: release whole chunks (no copy) and
        # cut the one holding the bound
        bound = None if final else self.max_t - self.window_us
        keep: list[dict[str, np.ndarray]] = []
        for k, c in enumerate(self.pending):
            t = c["t"]
            cut = len(t) if bound is None else int(np.searchsorted(t, bound, side="left"))
            if cut:
                self.released_t = int(t[cut - 1])
                self._emit(c if cut == len(t) else {n: v[:cut] for n, v in c.items()})
            if cut < len(t):
                keep = [{n: v[cut:] for n, v in c.items()}, *self.pending[k + 1:]]
                break
        self.pending = keep
        self.pending_rows = sum(len(c["t"]) for c in keep)

    def _emit(self, cols: dict[str, np.ndarray]) -> None:
        t = cols["t"]
        if self.t0 is None:
            self.t0 = int(t[0])
        self.t1 = int(t[-1])
        if self.index_step_us:
            kmax = (int(t[-1]) - self.t0) // self.index_step_us
            if kmax >= self.next_k:
                ks = np.arange(self.next_k, kmax + 1, dtype=np.int64)
                bounds = self.t0 + ks * self.index_step_us
                self.index_parts.append(self.count + np.searchsorted(t, bounds, side="left"))
                self.next_k = kmax + 1
        self.count += len(t)
        self.out.append(cols)
        self.out_rows += len(t)
        while self.out_rows >= self.rg_rows:
            self._write_group(self.rg_rows)

    def _write_group(self, nrows: int) -> None:
        # the first nrows of the released chunks, as views (no copy)
        pieces, taken = [], 0
        while taken < nrows:
            c = self.out[0]
            k = min(nrows - taken, len(c["t"]))
            pieces.append({n: v[:k] for n, v in c.items()})
            taken += k
            if k == len(c["t"]):
                self.out.pop(0)
            else:
                self.out[0] = {n: v[k:] for n, v in c.items()}
        self.out_rows -= nrows
        if self.writer is None:
            self.writer = JoinedParquetFile(self.path)
        if self.int_columns:
            columns = {f.name: [c[f.name] for c in pieces] for f in self.schema}
            self._submit(pqint.encode_int_row_group, columns, self.schema, self.zstd_level,
                         tuple(self.options["write_statistics"]))
        else:
            batches = [pa.RecordBatch.from_arrays(
                [arrow.from_numpy(c[f.name], f.type) for f in self.schema], schema=self.schema)
                for c in pieces]
            self._submit(encode_row_group, pa.Table.from_batches(batches, schema=self.schema),
                         self.options)

    def _submit(self, encode: Callable, *args: object) -> None:
        self.futures.append(self.executor.submit(encode, *args))
        while len(self.futures) > IN_FLIGHT or (self.futures and self.futures[0].done()):
            self._append_oldest()

    def _append_oldest(self) -> None:
        piece = self.futures.popleft().result()  # re-raises a write error
        self.writer.append(memoryview(piece))  # type: ignore[union-attr]

    # -- end
    def close(self) -> dict:
        """Flush everything; write the index if asked. Returns counts and the time span."""
        try:
            self._release(final=True)
            if self.out_rows:
                self._write_group(self.out_rows)
            while self.futures:
                self._append_oldest()
        except BaseException:
            for f in self.futures:
                f.cancel()
            if self.writer is not None:
                self.writer.abort()
            raise
        if self.writer is None:  # no rows at all: still an (empty) table
            pq.write_table(self.schema.empty_table(), self.path, **self.options)
        else:
            self.writer.close()
        stats = {"count": self.count, "t0_us": self.t0, "t1_us": self.t1,
                 "late_dropped": self.late, "late_first_position": self.late_first,
                 "reordered": self.reordered}
        return stats

    def index(self) -> np.ndarray:
        """``index[k]`` = first row with ``t >= t0 + k*step``; the last entry is ``count``."""
        parts = [*self.index_parts, np.array([self.count], dtype=np.int64)]
        return np.concatenate(parts).astype(np.int64)


def save_npy(path: Path, array: np.ndarray) -> None:
    with open(path, "wb") as f:
        np.lib.format.write_array(f, np.ascontiguousarray(array), allow_pickle=False)


def _move_body(f: io.BufferedRandom, src: int, dst: int, nbytes: int,
               chunk: int = 1 << 24) -> None:
    """Move ``nbytes`` at ``src`` to ``dst < src`` within ``f``, a chunk at a time."""
    if dst > src:
        raise BagError(f"{f.name}: cannot move a .npy body forward ({src} to {dst})")
    done = 0
    while done < nbytes:
        f.seek(src + done)
        buf = f.read(min(chunk, nbytes - done))
        f.seek(dst + done)
        f.write(buf)
        done += len(buf)


def shrink_npy(path: Path, n: int) -> None:
    """Cut a C-ordered ``.npy`` on disk to its first ``n`` rows (header rewritten in place).

    Frame files are laid out for the connection's message count; dropped duplicates leave rows
    unused at the end, which this removes without copying the rest.
    """
    with open(path, "r+b") as f:
        version = np.lib.format.read_magic(f)
        read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                else np.lib.format.read_array_header_2_0)
        shape, fortran, dtype = read(f)
        data_start = f.tell()
        assert not fortran
        if shape[0] == n:
            return
        new_shape = (n, *shape[1:])
        # numpy's own header for the new shape, so the file is byte for byte what np.save (or a
        # stack written whole, frame_rows.write_stack) gives for the same array
        header = io.BytesIO()
        write = (np.lib.format.write_array_header_1_0 if version == (1, 0)
                 else np.lib.format.write_array_header_2_0)
        write(header, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                       "shape": new_shape})
        head = header.getvalue()
        row = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize
        if len(head) != data_start:
            # a shape written shorter crossed numpy's 64-byte header alignment: the body moves
            _move_body(f, data_start, len(head), n * row)
        f.seek(0)
        f.write(head)
        f.truncate(len(head) + n * row)
