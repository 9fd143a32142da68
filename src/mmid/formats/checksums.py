"""SHA256SUMS: ``sha256sum``-style lines, ``<hex>  <path>``, sorted by path."""

from __future__ import annotations

import hashlib
from pathlib import Path

from mmid.errors import ReleaseCorrupt


def text_entry(text: str) -> dict:
    """The manifest entry of a text the release build writes: its size and sha256."""
    b = text.encode()
    return {"size": len(b), "sha256": hashlib.sha256(b).hexdigest()}


def sums_text(files: dict[str, dict]) -> str:
    """SHA256SUMS of ``files`` (path -> entry with ``sha256``), checkable by ``sha256sum -c``."""
    return "".join(f"{files[rel]['sha256']}  {rel}\n" for rel in sorted(files))


def read_sums(path: Path) -> dict[str, str]:
    """Path -> sha256 of a SHA256SUMS file."""
    out = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        h, sep, rel = line.partition("  ")
        if not sep or len(h) != 64:
            raise ReleaseCorrupt(f"{path}: line {n} is not '<sha256>  <path>'")
        out[rel] = h
    return out
