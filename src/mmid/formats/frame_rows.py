"""A stream's frames in the ingest directory, read one at a time from whichever form ingest kept.

Ingest stacks a raw stream (``sensor_msgs/Image``) decoded in ``frames/{stream}.npy``. A stream
recorded compressed (JPEG or PNG colour, compressedDepth) is kept as recorded,
``frames/recorded/{stream}.parquet``, and only stacked decoded as well where ingest's
``keep_decoded_frames`` asks: its frames are decoded here as they are read, by the decoder
ingest checked them with (``mmid.formats.images``). The same bytes through the same pinned
libraries give the same pixels, so a reader sees what the decoded stack would hold, and the
recording's frames take a tenth of the disk (a native 1920x1080 JPEG is about 0.2 MB, its
pixels 6.2 MB; at the paper's scale the decoded D435i stacks alone were 2.6 GB a recording).

``open_frames`` picks the form; both readers have ``shape`` ``(N, ...)``, ``dtype``,
``row(i, out=None)`` and ``close()``, and are context managers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import IntermediateCorrupt, IntermediateMissing, MmidError
from mmid.formats.files import read_json
from mmid.formats.images import ImageDecodeError, decode_compressed_image
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.npy import NpyOut, NpyRows
from mmid.formats.release_layout import RECORDED_FRAME_SCHEMA

DEFAULT_DEPTH_SCALE_M = 0.001


class RecordedRows:
    """The frames of a recorded-frames table, decoded one at a time.

    Reads a row group (32 frames' bytes) at a time and keeps the last one, so a sequential
    reader reads the table once and a random one (calibration's pairs) a row group a frame.
    ``depth_scale_m`` is the scale ingest converted 32FC1 compressedDepth with; ``corrupt`` the
    error a damaged table raises (a release's reader raises its own).
    """

    def __init__(self, path: Path, depth_scale_m: float = DEFAULT_DEPTH_SCALE_M,
                 corrupt: type[MmidError] = IntermediateCorrupt) -> None:
        self.path, self.depth_scale_m, self.corrupt = Path(path), float(depth_scale_m), corrupt
        try:
            self.file = pq.ParquetFile(self.path)
        except (OSError, ValueError) as exc:
            raise self.corrupt(f"{self.path}: not a recorded-frames table: {exc}") from exc
        self.group: int | None = None
        self.formats: list[str] = []
        self.data: list[bytes] = []
        try:
            if self.file.schema_arrow != RECORDED_FRAME_SCHEMA:
                raise self.corrupt(f"{self.path}: schema {self.file.schema_arrow} is not the "
                                   f"recorded frames' {RECORDED_FRAME_SCHEMA}")
            md = self.file.metadata
            sizes = [md.row_group(g).num_rows for g in range(md.num_row_groups)]
            self.starts = np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)])
            n = int(self.starts[-1])
            if n == 0:
                raise self.corrupt(f"{self.path}: no frames")
            first = self._decode(0)
        except BaseException:
            self.file.close()
            raise
        self.shape: tuple[int, ...] = (n, *first.shape)
        self.dtype = first.dtype

    def _decode(self, i: int) -> np.ndarray:
        g = int(np.searchsorted(self.starts, i, side="right")) - 1
        if g != self.group:
            t = self.file.read_row_group(g)
            index = t.column("index").to_numpy()
            first = int(self.starts[g])
            if not np.array_equal(index, np.arange(first, first + index.size)):
                raise self.corrupt(f"{self.path}: row group {g} is indexed "
                                   f"{index[:3].tolist()}..., not from frame {first}")
            self.formats = t.column("format").to_pylist()
            self.data = t.column("data").to_pylist()
            self.group = g
        k = i - int(self.starts[g])
        try:
            return decode_compressed_image(self.formats[k], self.data[k], self.depth_scale_m)
        except ImageDecodeError as exc:
            raise self.corrupt(f"{self.path}: frame {i}: {exc}") from exc

    def row(self, i: int, out: np.ndarray | None = None) -> np.ndarray:
        """Frame ``i`` decoded; copied into ``out`` (its shape and dtype) if given."""
        if not 0 <= i < self.shape[0]:
            raise IndexError(f"{self.path}: frame {i} of {self.shape[0]}")
        if out is not None and (out.shape != self.shape[1:] or out.dtype != self.dtype):
            raise ValueError(f"{self.path}: buffer {out.dtype}{list(out.shape)} does not hold "
                             f"a frame of {self.dtype}{list(self.shape[1:])}")
        img = self._decode(i)
        if img.shape != self.shape[1:] or img.dtype != self.dtype:
            raise self.corrupt(f"{self.path}: frame {i} decodes to {img.dtype}"
                               f"{list(img.shape)}, frame 0 to {self.dtype}"
                               f"{list(self.shape[1:])}")
        if out is None:
            return img
        np.copyto(out, img)
        return out

    def close(self) -> None:
        self.data, self.formats, self.group = [], [], None
        self.file.close()

    def __enter__(self) -> RecordedRows:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _depth_scale(layout: IngestLayout, stream: str) -> float:
    """The scale ingest turned 32FC1 depth into counts with (the report has it for those)."""
    if not layout.report.exists():
        return DEFAULT_DEPTH_SCALE_M
    info = read_json(layout.report).get("streams", {}).get("frames", {}).get(stream, {})
    return float(info.get("depth_scale_m", DEFAULT_DEPTH_SCALE_M))


def open_frames(layout: IngestLayout, stream: str) -> NpyRows | RecordedRows:
    """``stream``'s frames in the ingest directory ``layout``: the decoded stack where ingest
    wrote one, else its recorded table, decoded on read."""
    stack = layout.frames(stream)
    if stack.exists():
        return NpyRows(stack)
    recorded = layout.recorded_frames(stream)
    if recorded.exists():
        return RecordedRows(recorded, _depth_scale(layout, stream))
    raise IntermediateMissing(f"{layout.root}: no {stream} frames ({stack.name} or "
                              f"{recorded.relative_to(layout.root)})")


def has_frames(layout: IngestLayout, stream: str) -> bool:
    """Whether ingest kept ``stream``'s frames in either form."""
    return layout.frames(stream).exists() or layout.recorded_frames(stream).exists()


def read_frames(layout: IngestLayout, stream: str) -> np.ndarray:
    """Every frame of ``stream`` in one array (short recordings, tests, figures)."""
    with open_frames(layout, stream) as rows:
        out = np.empty(rows.shape, rows.dtype)
        for i in range(rows.shape[0]):
            rows.row(i, out[i])
        return out


def write_stack(rows: NpyRows | RecordedRows, path: Path) -> None:
    """The frames of ``rows`` as a decoded ``.npy`` stack at ``path``, a frame at a time."""
    out = NpyOut(path, rows.dtype, rows.shape)
    try:
        buf = np.empty(rows.shape[1:], rows.dtype)
        for i in range(rows.shape[0]):
            out.write(i, rows.row(i, buf))
    finally:
        out.close()


def check_frame_indices(rows: NpyRows | RecordedRows, indices: np.ndarray, stream: str,
                        error: type[MmidError]) -> None:
    """Raise ``error`` (the reading stage's) when a frame index (-1: none) is past ``rows``:
    the ingest's stamps name more frames than its frames hold, which a damaged or
    half-replaced ingest directory gives. Checked once before a stage's loop, not per row."""
    idx = np.asarray(indices, dtype=np.int64)
    past = idx[idx >= rows.shape[0]]
    if past.size:
        raise error(f"{rows.path}: {stream} holds {rows.shape[0]} frames, the ingest's stamps "
                    f"name frame {int(past.max())} ({past.size} past the end): rebuild the "
                    "recording's ingest")
