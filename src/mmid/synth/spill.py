"""Arrays as long as the recording, kept off the heap: appended to a file as they are made,
read back in windows.

A recording's frames, events and truth grow with its duration; held in memory, a 300-s
recording would not fit. ``column(directory, ...)`` gives an appender: with a directory its rows
go to a raw file there and ``finish()`` returns a :class:`SpilledArray` that reads them back in
bounded windows; without one (a test's small recording) ``finish()`` returns a plain ndarray.
Readers use ``len``, integer and slice indexing, iteration over rows and :func:`blocks`, which
serve both kinds alike, so the writer never asks which it has.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from mmid.formats.files import raise_if_disk_full

# Bytes one read brings in: the window a sequential reader walks through.
WINDOW_BYTES = 8 << 20


class SpilledArray:
    """A read-only (N, *row_shape) array in a raw C-order file, read in windows."""

    def __init__(self, path: Path, dtype: np.dtype, row_shape: tuple[int, ...], n: int) -> None:
        self.path = Path(path)
        self.dtype = np.dtype(dtype)
        self.row_shape = tuple(row_shape)
        self.n = int(n)
        self._row_items = int(np.prod(self.row_shape, dtype=np.int64))
        self._window_rows = max(1, WINDOW_BYTES // max(1, self._row_items * self.dtype.itemsize))
        self._lo, self._data = 0, np.empty((0, *self.row_shape), dtype=self.dtype)
        self._file: BinaryIO | None = None

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.n, *self.row_shape)

    @property
    def size(self) -> int:
        return self.n * self._row_items

    @property
    def ndim(self) -> int:
        return 1 + len(self.row_shape)

    @property
    def nbytes(self) -> int:
        return self.size * self.dtype.itemsize

    def __len__(self) -> int:
        return self.n

    def _read(self, a: int, b: int) -> np.ndarray:
        if self._file is None:
            self._file = open(self.path, "rb")  # noqa: SIM115 - held open for the reads
        self._file.seek(a * self._row_items * self.dtype.itemsize)
        out = np.fromfile(self._file, dtype=self.dtype, count=(b - a) * self._row_items)
        return out.reshape((b - a, *self.row_shape))

    def rows(self, a: int, b: int) -> np.ndarray:
        """Rows ``a:b`` (0 <= a <= b <= N); a view into the current window where it holds them."""
        if not (0 <= a <= b <= self.n):
            raise IndexError(f"{self.path}: rows {a}:{b} outside 0:{self.n}")
        if not (self._lo <= a and b <= self._lo + len(self._data)):
            self._lo = a
            self._data = self._read(a, min(self.n, max(b, a + self._window_rows)))
        return self._data[a - self._lo:b - self._lo]

    def __getitem__(self, key: int | slice) -> np.ndarray:
        if isinstance(key, slice):
            a, b, step = key.indices(self.n)
            if step != 1:
                raise IndexError(f"{self.path}: only unit steps are read")
            return self.rows(a, max(a, b))
        k = int(key)
        if k < 0:
            k += self.n
        return self.rows(k, k + 1)[0]

    def __iter__(self) -> Iterator[np.ndarray]:
        for k in range(self.n):
            yield self[k]

    def __array__(self, dtype: np.dtype | None = None, copy: bool | None = None) -> np.ndarray:
        out = self._read(0, self.n)
        return out if dtype is None else out.astype(dtype)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        self._data = np.empty((0, *self.row_shape), dtype=self.dtype)


class Column:
    """Appends rows of one array; ``finish()`` gives the whole array (in memory or spilled)."""

    def __init__(self, directory: Path | None, name: str, row_shape: tuple[int, ...],
                 dtype: np.dtype) -> None:
        self.row_shape = tuple(row_shape)
        self.dtype = np.dtype(dtype)
        self.n = 0
        self._blocks: list[np.ndarray] = []
        self.path = None if directory is None else Path(directory) / f"{name}.bin"
        self._file = None if self.path is None else open(self.path, "wb")  # noqa: SIM115

    def append(self, rows: np.ndarray) -> None:
        """Append rows (shape (k, *row_shape)) or one row (shape row_shape)."""
        a = np.ascontiguousarray(rows, dtype=self.dtype)
        if a.shape == self.row_shape:
            a = a[None]
        if a.shape[1:] != self.row_shape:
            raise ValueError(f"rows of shape {a.shape[1:]} appended to a column of "
                             f"{self.row_shape}")
        self.n += len(a)
        if self._file is None:
            self._blocks.append(a.copy())
            return
        try:
            self._file.write(a.tobytes())
        except OSError as e:
            raise_if_disk_full(e, self.path)
            raise

    def finish(self) -> np.ndarray | SpilledArray:
        if self._file is None:
            if not self._blocks:
                return np.empty((0, *self.row_shape), dtype=self.dtype)
            out = self._blocks[0] if len(self._blocks) == 1 else np.concatenate(self._blocks)
            self._blocks = []
            return out
        try:
            self._file.close()
        except OSError as e:
            raise_if_disk_full(e, self.path)
            raise
        return SpilledArray(self.path, self.dtype, self.row_shape, self.n)


def column(directory: Path | None, name: str, row_shape: tuple[int, ...] = (),
           dtype: np.dtype | type = np.float64) -> Column:
    """An appender for array ``name``: spilled into ``directory``, or in memory where None."""
    return Column(directory, name, row_shape, np.dtype(dtype))


def blocks(a: np.ndarray | SpilledArray, max_bytes: int = WINDOW_BYTES
           ) -> Iterator[tuple[int, np.ndarray]]:
    """(first row, rows) in order over ``a``, about ``max_bytes`` at a time."""
    n = len(a)
    row_bytes = max(1, int(np.prod(a.shape[1:], dtype=np.int64)) * a.dtype.itemsize)
    step = max(1, max_bytes // row_bytes)
    for k in range(0, n, step):
        yield k, a[k:min(n, k + step)]
