"""The stage's inputs: IMU tables and event streams of the ingest directory, read and checked
(time order, finite gyro) before any signal is built from them."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import SyncInputError
from mmid.formats import arrow
from mmid.progress import Progress

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Imu:
    t: np.ndarray  # float64 µs, the sensor's clock
    gyro: np.ndarray  # (N, 3) rad/s
    t_record: np.ndarray | None = None  # host clock, µs


@dataclass(frozen=True)
class EventStream:
    """Event timestamps of one camera, read in chunks (so a recording never sits in memory)."""

    chunks: Callable[[], Iterable[np.ndarray]]
    span: tuple[float, float]  # first and last event, the camera's clock
    count: int
    # per message: its last event (camera clock) and its record time (host), µs; or None
    packets: tuple[np.ndarray, np.ndarray] | None = None

    def with_packets(self, path: Path) -> EventStream:
        """This stream with the messages of ``path`` (ingest's ``events/{cam}.packets.parquet``)
        when it exists."""
        if not path.exists():
            return self
        try:
            table = arrow.read_parquet(path, columns=["t_last", "t_record"])
        except (OSError, ValueError, KeyError) as exc:
            raise SyncInputError(f"{path}: cannot read the event messages: {exc}") from exc
        t = arrow.to_numpy(table.column("t_last")).astype(np.float64)
        rec = arrow.to_numpy(table.column("t_record")).astype(np.float64)
        return dataclasses.replace(self, packets=(t, rec))

    @classmethod
    def from_array(cls, t: np.ndarray, chunk: int = 1 << 20) -> EventStream:
        t = np.asarray(t, dtype=np.int64)
        span = (float(t[0]), float(t[-1])) if t.size else (0.0, -1.0)
        return cls(lambda: (t[i:i + chunk] for i in range(0, t.size, chunk)), span, int(t.size))

    @classmethod
    def from_parquet(cls, path: Path, view: np.ndarray | None = None) -> EventStream:
        """Column ``t`` of an events parquet, row group by row group; with ``view`` (a bool
        image of the camera's recorded size), only the events of the pixels it marks (``span``
        and ``count`` stay the file's: the camera recorded over all of it)."""
        try:
            pf = pq.ParquetFile(path)
        except (OSError, ValueError) as exc:
            raise SyncInputError(f"{path}: cannot open the events: {exc}") from exc
        n_groups = pf.metadata.num_row_groups
        count = pf.metadata.num_rows
        if count == 0:
            return cls(lambda: iter(()), (0.0, -1.0), 0)
        first = arrow.to_numpy(pf.read_row_group(0, columns=["t"]).column("t"))
        last = arrow.to_numpy(pf.read_row_group(n_groups - 1, columns=["t"]).column("t"))
        span = (float(first[0]), float(last[-1]))

        def chunks() -> Iterator[np.ndarray]:
            f = pq.ParquetFile(path)
            prog = Progress(f"sync: reading {path.name}", total=count, logger=log)
            prev = None
            for g in range(f.metadata.num_row_groups):
                group = f.read_row_group(g, columns=["t"] if view is None else ["t", "x", "y"])
                t = arrow.to_numpy(group.column("t"))
                if t.size and ((prev is not None and t[0] < prev) or np.any(np.diff(t) < 0)):
                    raise SyncInputError(f"{path}: row group {g}: timestamps are not sorted")
                if t.size:
                    prev = t[-1]
                prog.update(t.size)
                if view is not None:
                    t = t[_in_view(view, arrow.to_numpy(group.column("x")),
                                   arrow.to_numpy(group.column("y")), f"{path}: row group {g}")]
                yield t
            prog.close()

        return cls(chunks, span, int(count))


def _in_view(view: np.ndarray, x: np.ndarray, y: np.ndarray, where: str) -> np.ndarray:
    """Which events at pixels (x, y) fall on the pixels ``view`` marks."""
    h, w = view.shape
    if x.size and (int(x.max()) >= w or int(y.max()) >= h):
        raise SyncInputError(f"{where}: an event at x {int(x.max())} or y {int(y.max())} "
                             f"lies outside the {w}x{h} sensor")
    return view[y.astype(np.intp), x.astype(np.intp)]


def read_imu(path: Path) -> Imu:
    """Header stamps and gyro of an IMU table, checked to be in time order."""
    try:
        table = arrow.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise SyncInputError(f"{path}: cannot read the IMU table: {exc}") from exc
    missing = [c for c in ("t", "gx", "gy", "gz") if c not in table.column_names]
    if missing:
        raise SyncInputError(f"{path}: missing column(s) {', '.join(missing)}")
    t = arrow.to_numpy(table.column("t")).astype(np.int64)
    gyro = np.stack([arrow.to_numpy(table.column(c)).astype(np.float64)
                     for c in ("gx", "gy", "gz")], axis=1)
    if t.size < 10:
        raise SyncInputError(f"{path}: only {t.size} IMU samples")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        r = int(back[0]) + 1
        raise SyncInputError(f"{path}: row {r}: timestamp {t[r]} does not advance "
                             f"(previous row {t[r - 1]})")
    bad = np.flatnonzero(~np.isfinite(gyro).all(axis=1))
    if bad.size:
        raise SyncInputError(f"{path}: row {int(bad[0])}: gyro is not finite")
    t_rec = arrow.to_numpy(table.column("t_record")).astype(np.int64) \
        if "t_record" in table.column_names else None
    return Imu(t.astype(np.float64), gyro, None if t_rec is None else t_rec.astype(np.float64))
