"""Stacks of frames as ``.npy`` files, written and read one frame at a time."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mmid.errors import IntermediateCorrupt, MmidError

# .npy files of many frames, streamed: memmaps would do, but their pages count as the
# process's memory until unmapped, so a long recording would look (and under a cluster's
# memory limit, behave) as if it needed its whole size.

class NpyOut:
    """A ``.npy`` file of ``(N, *frame)`` filled one sample at a time.

    The file is laid out by ``np.lib.format.open_memmap`` (header, then a sparse body); frames
    go in with ``os.pwrite``, which keeps resident memory flat however many samples there are.
    """

    def __init__(self, path: Path, dtype: type, shape: tuple[int, ...]) -> None:
        self.path, self.shape, self.dtype = path, tuple(shape), np.dtype(dtype)
        self.frame_bytes = int(np.prod(shape[1:], dtype=np.int64)) * self.dtype.itemsize
        if shape[0] == 0:
            np.save(path, np.zeros(shape, dtype=dtype))
            self.fd = None
            return
        mm = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
        self.offset = int(mm.offset)
        del mm
        self.fd = os.open(path, os.O_WRONLY)

    def write(self, i: int, frame: np.ndarray) -> None:
        buf = np.ascontiguousarray(frame)
        if buf.nbytes != self.frame_bytes:
            raise ValueError(f"{self.path}: frame of {buf.nbytes} bytes, expected "
                             f"{self.frame_bytes}")
        view = memoryview(buf).cast("B")
        pos = self.offset + i * self.frame_bytes
        while view:  # pwrite may write less than asked (a signal, a very large frame)
            n = os.pwrite(self.fd, view, pos)
            view, pos = view[n:], pos + n

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class NpyRows:
    """Rows of a C-ordered .npy (``(N, *row)``) read one at a time with plain reads.

    A file that is not such an array, or is shorter than its header says, raises ``corrupt``
    naming it: the reading side's error (``IntermediateCorrupt`` for work/, the dataset
    reader's ``ReleaseCorrupt``).
    """

    def __init__(self, path: Path, corrupt: type[MmidError] = IntermediateCorrupt) -> None:
        self.path, self.corrupt = path, corrupt
        self.f = open(path, "rb")  # noqa: SIM115 - closed by close()
        try:
            version = np.lib.format.read_magic(self.f)
            read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                    else np.lib.format.read_array_header_2_0)
            self.shape, fortran, self.dtype = read(self.f)
            if fortran or not self.shape or self.dtype.hasobject:
                raise ValueError("expected a C-ordered array of numbers with a sample axis")
            self.offset = self.f.tell()
            self.row_items = int(np.prod(self.shape[1:], dtype=np.int64))
            need = self.offset + self.shape[0] * self.row_items * self.dtype.itemsize
            size = os.fstat(self.f.fileno()).st_size
            if size < need:
                raise ValueError(f"{size} bytes, its header ({self.dtype}{list(self.shape)}) "
                                 f"needs {need}")
        except ValueError as exc:
            self.f.close()
            raise corrupt(f"{path}: not a readable .npy stack: {exc}") from None

    def row(self, i: int, out: np.ndarray | None = None) -> np.ndarray:
        """Row ``i``; read into ``out`` (C-contiguous, the row's shape and dtype) if given.

        Reading into the same buffer every time spares the page faults of a fresh tens-of-MB
        array per row, which cost as much as the read itself.
        """
        if out is None:
            out = np.empty(self.shape[1:], self.dtype)
        elif out.shape != tuple(self.shape[1:]) or out.dtype != self.dtype \
                or not out.flags.c_contiguous:
            raise ValueError(f"{self.path}: buffer {out.dtype}{list(out.shape)} does not hold "
                             f"a row of {self.dtype}{list(self.shape[1:])}")
        view = memoryview(out.reshape(-1)).cast("B")
        self.f.seek(self.offset + i * self.row_items * self.dtype.itemsize)
        got = 0
        while got < len(view):
            n = self.f.readinto(view[got:])
            if not n:
                raise self.corrupt(f"{self.path}: truncated at sample {i}")
            got += n
        return out

    def close(self) -> None:
        self.f.close()

    def __enter__(self) -> NpyRows:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
