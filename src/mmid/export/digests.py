"""A raw recording's digest, by content, cached by stat (the release records it)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from mmid.errors import ReleaseIncomplete
from mmid.formats.files import read_json, sha256_file, write_json


def files_under(root: Path) -> list[Path]:
    """Every file below ``root``, sorted (the order files.json and digests list them in)."""
    return sorted(p for p in root.rglob("*") if p.is_file())


def raw_digest(path: Path, cache_dir: Path | None = None) -> dict:
    """Size and sha256 of a raw recording (a file, or a bag directory), cached by stat.

    A directory's sha256 is that of its ``sha256sum``-style listing (``<hex>  <relpath>``
    lines, sorted). The cache is keyed by path, size, mtime and inode, so touching a bag costs
    one rehash and gives the same digest; the raw file is only ever opened for reading.
    """
    path = Path(path)
    if not path.exists():
        raise ReleaseIncomplete(f"{path}: raw recording not found")
    files = [path] if path.is_file() else files_under(path)
    sig = [[str(f.relative_to(path)) if f != path else "", f.stat().st_size,
            f.stat().st_mtime_ns, f.stat().st_ino] for f in files]
    cache = None
    if cache_dir is not None:
        key = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:24]
        cache = Path(cache_dir) / f"{key}.json"
        if cache.exists():
            doc = read_json(cache)
            if doc.get("sig") == sig:
                return {"size": doc["size"], "sha256": doc["sha256"]}
    size = sum(s[1] for s in sig)
    if path.is_file():
        digest = sha256_file(path)
    else:
        listing = "".join(f"{sha256_file(f)}  {f.relative_to(path).as_posix()}\n"
                          for f in files)
        digest = hashlib.sha256(listing.encode()).hexdigest()
    if cache is not None:
        write_json(cache, {"path": str(path), "sig": sig, "size": size, "sha256": digest})
    return {"size": size, "sha256": digest}
