"""Files every stage writes: atomic outputs, deterministic JSON, SHA-256.

A rule's output appears whole or not at all (``atomic_path``), and the same object always
gives the same JSON bytes (``dumps_json``): the two properties a byte-stable release rests on.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mmid.errors import DiskFull

log = logging.getLogger(__name__)

# A full disk, or a full quota: the same for a build, and for the person who must free space.
_NO_SPACE = (errno.ENOSPC, errno.EDQUOT)
_NEARLY_FULL = 1 << 20  # bytes


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``target`` and move it into place only on success.

    Works for files and directories: write into the yielded path, and on a clean exit it
    replaces ``target`` in one rename. On an exception the temporary is removed, so a failed
    step never leaves a half-written output behind; a full file system raises
    :class:`mmid.errors.DiskFull` naming ``target``. Temporaries of ``target`` that a killed
    earlier run left (``.{name}.tmp-{pid}``) are removed first: only one job writes an output
    at a time, so any that exist are dead.
    """
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        _remove_temporaries(target)
        tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    except OSError as e:
        if e.errno in _NO_SPACE:
            raise _disk_full(target, e, target) from e
        raise
    try:
        yield tmp
        if target.exists() and target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(tmp, target)
    except BaseException as e:
        full = isinstance(e, OSError) and _out_of_space(e, target)
        writing = _being_written(target, tmp, e) if full else target
        _remove(tmp)
        if full:
            raise _disk_full(target, e, writing) from e
        raise


def raise_if_disk_full(e: OSError, target: str | Path) -> None:
    """Raise :class:`mmid.errors.DiskFull` naming ``target`` where ``e`` is a full file system;
    for writers that must stage outside ``atomic_path`` (e.g. a rosbag2 directory, whose
    storage file is named after it). Returns where ``e`` is some other failure."""
    target = Path(target)
    if _out_of_space(e, target):
        raise _disk_full(target, e, target) from e


def _out_of_space(e: OSError, target: Path) -> bool:
    # Some writers lose the errno: numpy's tofile says only "N requested and M written". A
    # write that failed while the file system has next to nothing left ran out of space.
    if e.errno is not None:
        return e.errno in _NO_SPACE
    return shutil.disk_usage(target.parent).free < _NEARLY_FULL


def _remove_temporaries(target: Path) -> None:
    prefix = f".{target.name}.tmp-"
    with os.scandir(target.parent) as entries:
        stale = [Path(e.path) for e in entries if e.name.startswith(prefix)]
    for p in stale:
        log.warning("removing %s, left by an interrupted run", p)
        _remove(p)


def _being_written(target: Path, tmp: Path, e: OSError) -> Path:
    """The file the failed write was into, under its final name: the error's own file, or a
    directory output's newest file (the writers fill one file at a time)."""
    if e.filename:
        f = Path(e.filename)
        return target / f.relative_to(tmp) if f.is_relative_to(tmp) else f
    if not tmp.is_dir():
        return target
    files = [(p.stat().st_mtime_ns, p) for p in tmp.rglob("*") if p.is_file()]
    return target / max(files)[1].relative_to(tmp) if files else target


def _disk_full(target: Path, e: OSError, writing: Path) -> DiskFull:
    fs = target.resolve().parent
    while not os.path.ismount(fs):
        fs = fs.parent
    free_mb = shutil.disk_usage(fs).free / 1e6
    what = "it" if writing == target else str(writing)
    return DiskFull(f"{target}: no space left on {fs} while writing {what} "
                    f"[{errno.errorcode.get(e.errno, 'no errno')}]; the partial output was "
                    f"removed ({free_mb:.1f} MB free now). Free some space and run the same "
                    f"command again.")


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


def json_sha256(obj: object) -> str:
    """SHA-256 (hex) of ``obj``'s deterministic JSON (``dumps_json``)."""
    return hashlib.sha256(dumps_json(obj).encode()).hexdigest()


def sha256_file(path: str | Path, chunk: int = 1 << 22) -> str:
    """The file's SHA-256, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()
