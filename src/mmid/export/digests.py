"""A raw recording's digest, by content, cached by stat (the release records it)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from mmid.errors import ReleaseIncomplete
from mmid.formats.files import read_json, sha256_file, write_json


def files_under(root: Path) -> list[Path]:
    """Every file below ``root``, sorted (the order files.json and digests list them in)."""
    return sorted(p for p in root.rglob("*") if p.is_file())


def raw_digest(path: Path | list[Path], cache_dir: Path | None = None) -> dict:
    """Size and sha256 of a raw recording (a file, a bag directory, or the list of a split
    recording's files), cached by stat.

    A directory's sha256 is that of its ``sha256sum``-style listing (``<hex>  <relpath>``
    lines, sorted); a list's that of the same listing of its files by name, in the order
    given. The cache is keyed by path, size, mtime and inode, so touching a bag costs one
    rehash and gives the same digest; the raw file is only ever opened for reading.
    """
    listed = isinstance(path, list | tuple) and len(path) != 1
    if isinstance(path, list | tuple):
        paths = [Path(p) for p in path]
        path = paths[0]
    else:
        path = Path(path)
        paths = [path]
    for p in paths:
        if not p.exists():
            raise ReleaseIncomplete(f"{p}: raw recording not found")
    if listed:
        files = paths
        names = [f.name for f in files]
        key_text = "\n".join(str(f.resolve()) for f in files)
    else:
        files = [path] if path.is_file() else files_under(path)
        names = [f.relative_to(path).as_posix() for f in files]
        key_text = str(path.resolve())
    labels = [str(f) if listed else str(f.relative_to(path)) if f != path else ""
              for f in files]
    sig = [[lab, f.stat().st_size, f.stat().st_mtime_ns, f.stat().st_ino]
           for lab, f in zip(labels, files, strict=True)]
    cache = None
    if cache_dir is not None:
        key = hashlib.sha256(key_text.encode()).hexdigest()[:24]
        cache = Path(cache_dir) / f"{key}.json"
        if cache.exists():
            doc = read_json(cache)
            if doc.get("sig") == sig:
                return {"size": doc["size"], "sha256": doc["sha256"]}
    size = sum(s[1] for s in sig)
    if not listed and path.is_file():
        digest = sha256_file(path)
    else:
        listing = "".join(f"{sha256_file(f)}  {n}\n" for f, n in zip(files, names, strict=True))
        digest = hashlib.sha256(listing.encode()).hexdigest()
    if cache is not None:
        write_json(cache, {"path": key_text if listed else str(path), "sig": sig, "size": size,
                           "sha256": digest})
    return {"size": size, "sha256": digest}
