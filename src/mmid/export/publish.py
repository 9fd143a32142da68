"""Files into folders by hard link: an export folder's inputs, and its publication in a release."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from mmid.errors import ReleaseIncomplete
from mmid.formats import release_layout as layout
from mmid.formats.files import atomic_path, read_json, write_json


def link_or_copy(src: Path, dst: Path) -> None:
    """Hard-link ``src`` to ``dst``, or copy it where a link cannot cross file systems."""
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def publish_recording(export_dir: Path, dst: Path) -> int:
    """Hard-link (or copy, across file systems) an export folder into the release, atomically.

    Returns the number of files. The release copy shares inodes with ``work/{rec}/export``;
    every stage replaces files by rename, never writes into them, so the links stay exact.
    """
    export_dir, dst = Path(export_dir), Path(dst)
    if not (export_dir / layout.FILES).is_file():
        raise ReleaseIncomplete(f"{export_dir}: not a complete export (no {layout.FILES})")
    listed = read_json(export_dir / layout.FILES)
    # Only what files.json lists (and itself): Snakemake's .snakemake_timestamp in the
    # directory output is bookkeeping, not data.
    files = [export_dir / rel for rel in sorted(listed)] + [export_dir / layout.FILES]
    with atomic_path(dst) as tmp:
        for f in files:
            target = tmp / f.relative_to(export_dir)
            target.parent.mkdir(parents=True, exist_ok=True)
            link_or_copy(f, target)
    return len(files)


def publish_with_receipt(rec: str, export_dir: Path, dst: str | Path, receipt: Path) -> int:
    """:func:`publish_recording`, then a receipt outside the release (the publish rule's output).

    A directory() output inside the release would get Snakemake's .snakemake_timestamp, a
    file the release's checksums do not list. ``dst`` goes into the receipt as given.
    """
    n = publish_recording(Path(export_dir), Path(dst))
    write_json(receipt, {"recording": rec, "published": str(dst), "files": n})
    return n
