"""A camera's event store as render reads it: ingest's ``events/{cam}.parquet``, row group by
row group, with its description and time index (``mmid.formats.ingest_layout``).

The index finds the first and last row group a pass needs, so memory is bounded by one row
group, however long the recording.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import RenderInputError, RenderInputMissing
from mmid.formats import arrow
from mmid.formats.files import read_json
from mmid.formats.ingest_layout import IngestLayout


class EventStore:
    """A camera's ``events/{cam}.parquet`` with its ``.json`` description and time index."""

    def __init__(self, ingest_dir: Path, cam: str) -> None:
        layout = IngestLayout(ingest_dir)
        self.path = layout.events(cam)
        desc_path = layout.event_meta(cam)
        index_path = layout.event_index(cam)
        for p in (self.path, desc_path, index_path):
            if not p.exists():
                raise RenderInputMissing(f"{p}: missing (the event store of camera {cam!r})")
        desc = read_json(desc_path)
        try:
            self.width, self.height = int(desc["width"]), int(desc["height"])
            self.count = int(desc["count"])
            self.t0 = int(desc["t0_us"])
            self.step = int(desc["index_step_us"])
        except (KeyError, TypeError, ValueError) as exc:
            raise RenderInputError(f"{desc_path}: needs width, height, count, t0_us, "
                                   f"index_step_us ({exc!r})") from exc
        self.index = np.load(index_path, allow_pickle=False)
        if (self.index.ndim != 1 or self.index.dtype.kind not in "iu"
                or (self.index.size and (self.index[0] < 0 or self.index[-1] > self.count))
                or np.any(np.diff(self.index) < 0)):
            raise RenderInputError(f"{index_path}: not a non-decreasing row index within "
                                   f"0..{self.count}")
        if self.step <= 0:
            raise RenderInputError(f"{desc_path}: index_step_us={self.step} must be positive")
        self.file = pq.ParquetFile(self.path)
        meta = self.file.metadata
        self.group_rows = np.array([meta.row_group(g).num_rows
                                    for g in range(meta.num_row_groups)], dtype=np.int64)
        self.group_start = np.concatenate([[0], np.cumsum(self.group_rows)])
        if int(self.group_start[-1]) != self.count:
            raise RenderInputError(f"{self.path}: {int(self.group_start[-1])} rows but "
                                   f"{desc_path} says count={self.count}")
        names = set(self.file.schema_arrow.names)
        missing = {"t", "x", "y", "p"} - names
        if missing:
            raise RenderInputError(f"{self.path}: missing column(s) {sorted(missing)}")

    def row_at_or_before(self, t: int) -> int:
        """A row no later than the first row with time >= ``t`` (from the index alone)."""
        if self.index.size == 0:
            return 0
        k = (t - self.t0) // self.step
        if k < 0:
            return 0
        return int(self.index[min(int(k), self.index.size - 1)])

    def row_at_or_after(self, t: int) -> int:
        """A row no earlier than the first row with time >= ``t`` (from the index alone)."""
        if self.index.size == 0:
            return self.count
        k = -((self.t0 - t) // self.step)  # ceil((t - t0) / step)
        if k < 0:
            return 0
        if k >= self.index.size:
            return self.count
        return int(self.index[k])

    def groups(self, row_lo: int, row_hi: int) -> list[int]:
        """Row groups holding any row of ``[row_lo, row_hi)``."""
        return [g for g in range(self.group_rows.size)
                if self.group_start[g + 1] > row_lo and self.group_start[g] < row_hi]

    def read_group(self, g: int) -> tuple[np.ndarray, ...]:
        """Row group ``g`` as (t int64, x uint16, y uint16, p uint8) arrays."""
        table = self.file.read_row_group(g, columns=["t", "x", "y", "p"])
        out = []
        for name, dtype in (("t", np.int64), ("x", np.uint16), ("y", np.uint16),
                            ("p", np.uint8)):
            col = table.column(name)
            if col.null_count:
                raise RenderInputError(f"{self.path}: row group {g}: column {name!r} has nulls")
            arr = arrow.to_numpy(col)
            if arr.dtype != dtype:
                if name == "p" and arr.dtype == np.bool_:
                    arr = arr.view(np.uint8)
                else:
                    raise RenderInputError(f"{self.path}: row group {g}: column {name!r} is "
                                           f"{arr.dtype}, expected {np.dtype(dtype)}")
            out.append(arr)
        return tuple(out)
