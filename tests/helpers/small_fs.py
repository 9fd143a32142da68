"""A small file system of its own (tmpfs) for the disk-full tests, and filling it up."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


@contextlib.contextmanager
def small_fs(mount_point: Path, size_mb: int) -> Iterator[Path]:
    """Mount a ``size_mb`` tmpfs at ``mount_point`` for the block; skip where mounting is not
    permitted (it needs root, or CAP_SYS_ADMIN in a container)."""
    mount_point.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_mb}m,mode=0755", "tmpfs",
                        str(mount_point)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs for the disk-full test here "
                    f"(mount says: {r.stderr.strip() or r.returncode}); it needs root")
    try:
        yield mount_point
    finally:
        subprocess.run(["umount", "--lazy", str(mount_point)], check=True)


def free_bytes(path: Path) -> int:
    return shutil.disk_usage(path).free


def fill(path: Path, leave_bytes: int) -> Path:
    """Write a filler file under ``path`` so that about ``leave_bytes`` stay free; return it."""
    filler = path / "filler.bin"
    n = max(0, free_bytes(path) - leave_bytes)
    with open(filler, "wb") as f:
        chunk = b"\0" * (1 << 20)
        while n > 0:
            k = min(n, len(chunk))
            f.write(chunk[:k])
            n -= k
        f.flush()
        os.fsync(f.fileno())
    return filler
