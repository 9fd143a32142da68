"""``mmid verify``: every checksum, listing, split and table schema of a release, rechecked.

Each problem is a typed error (``ReleaseIncomplete``: something listed is missing;
``ReleaseChecksumMismatch``: bytes differ from their checksum; ``ReleaseCorrupt``: a file is
unreadable, unlisted or inconsistent), collected rather than raised, so one pass names them all.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import ReleaseChecksumMismatch, ReleaseCorrupt, ReleaseError, ReleaseIncomplete
from mmid.formats import release_layout as layout
from mmid.formats.checksums import read_sums
from mmid.formats.file_entries import describe_file
from mmid.formats.files import read_json, sha256_file
from mmid.formats.release_layout import (
    EVENT_SCHEMA,
    FRAME_SCHEMA,
    SPLITS,
    TABLE_SCHEMAS,
    ReleaseLayout,
)
from mmid.formats.sample_layout import SUPPORT

if TYPE_CHECKING:  # a type only: `import mmid.dataset` loads what reading needs (a test lists it)
    from mmid.progress import Progress


def _unreadable(rel: str, exc: Exception) -> ReleaseError:
    cls = ReleaseIncomplete if isinstance(exc, FileNotFoundError) else ReleaseCorrupt
    return cls(f"{rel}: unreadable ({exc})")


def check_recording(rec_dir: Path, rel_base: str) -> list[ReleaseError]:
    """Schemas and internal consistency of one recording folder (``rel_base``: its name)."""
    problems: list[ReleaseError] = []
    try:
        files = read_json(rec_dir / layout.FILES)
    except (OSError, ValueError) as exc:
        return [_unreadable(f"{rel_base}/{layout.FILES}", exc)]
    on_disk = {p.relative_to(rec_dir).as_posix() for p in rec_dir.rglob("*") if p.is_file()}
    for rel in sorted(on_disk - set(files) - {layout.FILES}):
        problems.append(ReleaseCorrupt(f"{rel_base}/{rel}: not listed in {layout.FILES}"))
    for rel in sorted(set(files) - on_disk):
        problems.append(ReleaseIncomplete(f"{rel_base}/{rel}: listed in {layout.FILES} but "
                                          "missing"))
    for pattern, schema in TABLE_SCHEMAS:
        for p in sorted(rec_dir.glob(pattern)):
            rel = p.relative_to(rec_dir).as_posix()
            if schema is EVENT_SCHEMA and rel.endswith(layout.TRIGGER_SUFFIX):
                continue
            try:
                pf = pq.ParquetFile(p)
            except Exception as exc:  # pyarrow raises several types for a corrupt file
                problems.append(ReleaseCorrupt(f"{rel_base}/{rel}: not a readable Parquet "
                                               f"file ({exc})"))
                continue
            got = pf.schema_arrow.remove_metadata()
            if not got.equals(schema):
                problems.append(ReleaseCorrupt(f"{rel_base}/{rel}: schema {got} differs from "
                                               f"{schema}"))
                continue
            if rel in files and files[rel].get("rows") != pf.metadata.num_rows:
                problems.append(ReleaseCorrupt(f"{rel_base}/{rel}: {pf.metadata.num_rows} "
                                               f"rows, {layout.FILES} says "
                                               f"{files[rel].get('rows')}"))
            if "t" in schema.names and schema is not FRAME_SCHEMA:
                problems += check_sorted(pf, f"{rel_base}/{rel}")
    for p in sorted(rec_dir.glob(layout.EVENT_INDEX_GLOB)):
        rel = p.relative_to(rec_dir).as_posix()
        idx = np.load(p, allow_pickle=False)
        events = rec_dir / layout.event_table(p.name.removesuffix(layout.EVENT_INDEX_SUFFIX))
        n = pq.ParquetFile(events).metadata.num_rows if events.exists() else -1
        if idx.dtype != np.int64 or idx.size == 0 or idx[-1] != n or np.any(np.diff(idx) < 0):
            problems.append(ReleaseCorrupt(f"{rel_base}/{rel}: not a non-decreasing int64 "
                                           f"index ending at the event count {n}"))
    for p in sorted(rec_dir.glob(layout.SAMPLE_META_GLOB)):
        cam = p.stem
        desc = read_json(p)
        for f in sorted(rec_dir.glob(layout.sample_files_glob(cam))):
            rel = f.relative_to(rec_dir).as_posix()
            try:
                got = describe_file(f, rel)["members"]
            except Exception as exc:  # zipfile/numpy raise several types for a corrupt file
                problems.append(ReleaseCorrupt(f"{rel_base}/{rel}: not a readable .npz "
                                               f"({exc})"))
                continue
            want = expected_members(desc["members"], got)
            if got != want:
                problems.append(ReleaseCorrupt(f"{rel_base}/{rel}: members {got} differ from "
                                               f"{want}"))
    return problems


def expected_members(described: dict, got: dict[str, str]) -> dict[str, str]:
    """The members ``samples/{cam}.json`` describes, as ``describe_file`` writes them, for a
    file whose members are ``got``: a null length (the sparse members') is the file's support
    length."""
    m = re.fullmatch(r"\w+\[(\d+)\]", got.get(SUPPORT, ""))
    n = int(m.group(1)) if m else None
    return {k: f"{v['dtype']}{[n if d is None else d for d in v['shape']]}"
            for k, v in described.items()}


def check_sorted(pf: pq.ParquetFile, name: str) -> list[ReleaseError]:
    """The first row group of ``pf`` whose ``t`` statistics are out of order, if any."""
    col = pf.schema_arrow.get_field_index("t")
    last = None
    for g in range(pf.metadata.num_row_groups):
        st = pf.metadata.row_group(g).column(col).statistics
        if st is None or not st.has_min_max:
            continue
        if st.min > st.max or (last is not None and st.min < last):
            return [ReleaseCorrupt(f"{name}: row group {g} is not sorted by t")]
        last = st.max
    return []


def release_problems(path: Path) -> list[ReleaseError]:
    """Every problem of a release folder as a typed error (empty when it verifies)."""
    release = ReleaseLayout(Path(path))
    root = release.root
    problems: list[ReleaseError] = []
    if not release.sums.is_file():
        return [ReleaseIncomplete(f"{release.sums}: missing")]
    listed: dict[str, str] = {}
    try:
        listed.update(read_sums(release.sums))
    except ReleaseError as exc:
        return [exc]
    if release.baseline_sums.is_file():
        try:
            listed.update({f"{layout.BASELINE_DIR}/{k}": v
                           for k, v in read_sums(release.baseline_sums).items()})
        except ReleaseError as exc:
            problems.append(exc)
    for rel, want in sorted(listed.items()):
        p = root / rel
        if not p.is_file():
            problems.append(ReleaseIncomplete(f"{rel}: listed in {layout.SHA256SUMS} but "
                                              "missing"))
        elif sha256_file(p) != want:
            problems.append(ReleaseChecksumMismatch(f"{rel}: sha256 mismatch"))
    on_disk = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    for rel in sorted(on_disk - set(listed) - {layout.SHA256SUMS, layout.BASELINE_SUMS}):
        problems.append(ReleaseCorrupt(f"{rel}: listed in neither {layout.SHA256SUMS} nor "
                                       f"{layout.BASELINE_SUMS}"))
    try:
        manifest = read_json(release.manifest)
    except (OSError, ValueError) as exc:
        problems.append(_unreadable(layout.MANIFEST, exc))
        manifest = {"files": {}}
    for rel, entry in sorted(manifest.get("files", {}).items()):
        if listed.get(rel) != entry.get("sha256"):
            problems.append(ReleaseChecksumMismatch(f"{rel}: {layout.MANIFEST} and "
                                                    f"{layout.SHA256SUMS} disagree"))
    for name in (layout.CROISSANT, layout.STATS_JSON):
        try:
            json.loads((root / name).read_text())
        except (OSError, ValueError) as exc:
            problems.append(_unreadable(name, exc))
    seen: dict[str, str] = {}
    for s in SPLITS:
        p = release.split_list(s)
        if not p.is_file():
            problems.append(ReleaseIncomplete(f"{layout.split_list(s)}: missing"))
            continue
        for n, rec in enumerate(p.read_text().split(), 1):
            if rec in seen:
                problems.append(ReleaseCorrupt(f"{layout.split_list(s)}: line {n}: {rec} is "
                                               f"also in {seen[rec]}"))
            seen[rec] = s
            if not release.recording(rec).is_dir():
                problems.append(ReleaseIncomplete(f"{layout.split_list(s)}: line {n}: no "
                                                  f"recording folder {rec}"))
    rec_root = release.recordings_dir
    for d in sorted(rec_root.iterdir()) if rec_root.is_dir() else []:
        rel_base = layout.recording_dir(d.name)
        if d.name not in seen:
            problems.append(ReleaseCorrupt(f"{rel_base}: in no split"))
        problems += check_recording(d, rel_base)
    return problems


# Files whose bytes matched SHA256SUMS in this process, by (path, size, mtime, inode, digest):
# datasets opened on the same release again (another split's, another modality's) hash
# nothing twice, and a file rewritten since is hashed again.
_MATCHED: set[tuple] = set()


def check_listed(root: Path, rels: list[str], progress: Progress | None = None) -> int:
    """Hash the release files ``rels`` (relative to ``root``) against its ``SHA256SUMS``;
    returns how many were hashed (the others matched before, in this process).

    Raises ``ReleaseIncomplete`` for a missing file, ``ReleaseCorrupt`` for one that
    ``SHA256SUMS`` does not list and ``ReleaseChecksumMismatch`` for one whose bytes differ,
    naming up to five files and the count.
    """
    release = ReleaseLayout(Path(root))
    if not release.sums.is_file():
        raise ReleaseIncomplete(f"{release.sums}: missing; is {release.root} a release folder?")
    listed = read_sums(release.sums)
    failed: dict[type, list[str]] = {}
    hashed = 0
    for rel in rels:
        p = release.root / rel
        if rel not in listed:
            failed.setdefault(ReleaseCorrupt, []).append(rel)
            continue
        try:
            st = p.stat()
        except FileNotFoundError:
            failed.setdefault(ReleaseIncomplete, []).append(rel)
            continue
        key = (str(p), st.st_size, st.st_mtime_ns, st.st_ino, listed[rel])
        if key not in _MATCHED:
            hashed += 1
            if sha256_file(p) != listed[rel]:
                failed.setdefault(ReleaseChecksumMismatch, []).append(rel)
                continue
            _MATCHED.add(key)
        if progress is not None:
            progress.update()
    what = {ReleaseChecksumMismatch: "fail their sha256 in", ReleaseIncomplete: "are missing, "
            "though listed in", ReleaseCorrupt: "are not listed in"}
    for cls in (ReleaseChecksumMismatch, ReleaseIncomplete, ReleaseCorrupt):
        if cls in failed:
            bad = failed[cls]
            more = f" and {len(bad) - 5} more" if len(bad) > 5 else ""
            raise cls(f"{release.root}: {len(bad)} file(s) {what[cls]} {layout.SHA256SUMS}: "
                      f"{', '.join(bad[:5])}{more}")
    return hashed


def verify_release(path: Path) -> list[str]:
    """Every problem of a release folder (empty when it verifies), each naming its file."""
    return [str(p) for p in release_problems(path)]
