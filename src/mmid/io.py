"""Small I/O helpers every stage shares: atomic outputs, deterministic JSON, progress."""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mmid.errors import MmidError

log = logging.getLogger(__name__)


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``target`` and move it into place only on success.

    Works for files and directories: write into the yielded path, and on a clean exit it
    replaces ``target`` in one rename. On an exception the temporary is removed, so a failed
    step never leaves a half-written output behind.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    _remove(tmp)
    try:
        yield tmp
        if target.exists() and target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(tmp, target)
    except BaseException:
        _remove(tmp)
        raise


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif p.exists() or p.is_symlink():
        p.unlink()


def _json_default(o: object) -> object:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def dumps_json(obj: object) -> str:
    """Deterministic JSON: sorted keys, fixed indentation, trailing newline."""
    return json.dumps(obj, indent=2, sort_keys=True, default=_json_default,
                      allow_nan=False) + "\n"


def write_json(path: str | Path, obj: object) -> None:
    """Write ``obj`` as deterministic JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(dumps_json(obj))


def read_json(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())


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
    """Rows of a C-ordered .npy (``(N, *row)``) read one at a time with plain reads."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.f = open(path, "rb")  # noqa: SIM115 - closed by close()
        version = np.lib.format.read_magic(self.f)
        read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                else np.lib.format.read_array_header_2_0)
        self.shape, fortran, self.dtype = read(self.f)
        if fortran or not self.shape:
            raise MmidError(f"{path}: expected a C-ordered array with a sample axis")
        self.offset = self.f.tell()
        self.row_items = int(np.prod(self.shape[1:], dtype=np.int64))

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
                raise MmidError(f"{self.path}: truncated at sample {i}")
            got += n
        return out

    def close(self) -> None:
        self.f.close()


class Progress:
    """Progress for long loops: a log line every ``every_s`` seconds, and at the end.

    Logging reaches the rule's log file; a terminal additionally sees the same lines.
    """

    def __init__(self, what: str, total: int | None = None, every_s: float = 5.0,
                 logger: logging.Logger | None = None) -> None:
        self.what, self.total, self.every_s = what, total, every_s
        self.done = 0
        self.log = logger or log
        self.t0 = self.t_last = time.monotonic()

    def update(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        if now - self.t_last >= self.every_s:
            self.t_last = now
            self._emit(now)

    def close(self) -> None:
        self._emit(time.monotonic(), final=True)

    def _emit(self, now: float, final: bool = False) -> None:
        el = now - self.t0
        rate = self.done / el if el > 0 else 0.0
        of = f"/{self.total}" if self.total else ""
        state = "done" if final else "..."
        self.log.info("%s: %d%s in %.1f s (%.0f/s) %s", self.what, self.done, of, el, rate, state)


def setup_logging(log_file: str | Path | None = None, level: int = logging.INFO) -> None:
    """Log to ``log_file`` (a rule's log) and to stderr, the way every workflow script does."""
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if log_file:
        Path(log_file).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(log_file, mode="w"))
    logging.basicConfig(level=level, handlers=handlers, force=True,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def sha256_file(path: str | Path, chunk: int = 1 << 22) -> str:
    """The file's SHA-256, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def limit_threads(n: int) -> None:
    """Hold OpenCV and the BLAS under numpy to ``n`` threads: a rule's declared ``threads``.

    Both otherwise start a thread per core in every job, so two single-threaded jobs on a
    two-core machine (or a one-core cluster slot) would each run several; OpenBLAS's idle
    threads also spin: calibration spent 10 of its 35 CPU-seconds that way.
    """
    import cv2
    from threadpoolctl import threadpool_limits

    n = max(1, int(n))
    cv2.setNumThreads(n)
    threadpool_limits(limits=n)
