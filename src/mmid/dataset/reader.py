"""Load a released mmid dataset with numpy and pyarrow alone.

    rel = open_release("release/0.1.0")
    for s in rel.samples("train", "davis", modalities=["depth", "acc"]):
        s["depth"]  # (H, W) float32 metres, 0 = invalid

Every timestamp is int64 microseconds in the reference (D435i) clock. The folder's file names
are ``mmid.formats.release_layout``'s; a missing file, split or member raises
``ReleaseIncomplete``, a damaged one ``ReleaseCorrupt`` (``ReleaseChecksumMismatch`` where a
member fails its CRC-32), all of them ``ReleaseError``.
"""

from __future__ import annotations

import io
import json
import math
import struct
import tokenize
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import (
    MissingDependency,
    ReleaseChecksumMismatch,
    ReleaseCorrupt,
    ReleaseIncomplete,
)
from mmid.formats import release_layout as layout
from mmid.formats.release_layout import EVENT_SCHEMA, SPLITS, ReleaseLayout
from mmid.formats.sample_layout import loaded_members, stored_members

if TYPE_CHECKING:
    from mmid.formats.frame_rows import RecordedRows
    from mmid.formats.npy import NpyRows

try:  # ISA-L inflates the deflated sample members ~1.5-2x faster; the standard library also can
    from isal import isal_zlib as _inflate
except ImportError:  # pragma: no cover - isal is a dependency of mmid, not of a reader
    import zlib as _inflate

@dataclass(frozen=True)
class Release:
    """An opened release folder: its splits and recordings."""

    root: Path
    splits: dict[str, list[str]]

    @property
    def recordings(self) -> list[str]:
        return sorted(r for recs in self.splits.values() for r in recs)

    def recording_dir(self, rec: str) -> Path:
        d = ReleaseLayout(self.root).recording(rec)
        if not d.is_dir():
            raise ReleaseIncomplete(f"{d}: no such recording in the release")
        return d

    def meta(self, rec: str) -> dict:
        return json.loads((self.recording_dir(rec) / layout.META).read_text())

    def sample_index(self, rec: str, camera: str) -> dict[str, np.ndarray]:
        """The recording's ``samples/{camera}.parquet`` as numpy columns."""
        p = self.recording_dir(rec) / layout.sample_table(camera)
        if not p.exists():
            raise ReleaseIncomplete(f"{p}: camera {camera!r} has no samples in {rec}")
        t = pq.read_table(p)
        return {c: t.column(c).to_numpy(zero_copy_only=False) for c in t.column_names}

    def sample(self, rec: str, camera: str, i: int,
               modalities: list[str] | None = None) -> dict[str, np.ndarray]:
        """Sample ``i`` of a recording: the chosen arrays (all by default), read alone."""
        path = self.recording_dir(rec) / layout.sample_file(camera, i)
        if not path.exists():
            raise ReleaseIncomplete(f"{path}: no sample {i} for camera {camera!r} in {rec}")
        return read_sample(path, modalities)

    def samples(self, split: str, camera: str,
                modalities: list[str] | None = None) -> Iterator[dict]:
        """Every sample of a split in recording, then sample order.

        Each item holds the chosen arrays plus ``rec``, ``index`` and ``t_ref``.
        """
        if split not in self.splits:
            raise ReleaseIncomplete(f"{self.root}: no split {split!r} (have "
                                    f"{sorted(self.splits)})")
        for rec in self.splits[split]:
            idx = self.sample_index(rec, camera)
            for i, t in zip(idx["sample"], idx["t_ref"], strict=True):
                item: dict = self.sample(rec, camera, int(i), modalities)
                item.update(rec=rec, index=int(i), t_ref=int(t))
                yield item

    def events(self, rec: str, camera: str, t0_us: int, t1_us: int) -> dict[str, np.ndarray]:
        """Events with ``t0_us <= t < t1_us`` (reference clock), read through the ms index."""
        return EventStore(self.recording_dir(rec), camera).window(t0_us, t1_us)

    def frames(self, rec: str, stream: str) -> NpyRows | RecordedRows:
        """A frame stream's frames, opened: ``shape`` ``(N, ...)``, ``dtype``, ``row(i)``.

        A stream released as recorded (``frames/recorded/``) is decoded frame by frame as it
        is read, with the decoder the pipeline used, which needs OpenCV (``pip install
        opencv-python-headless``; a stack needs nothing more than numpy); row ``i`` is the
        frame the stream's timestamp table indexes as ``i``.
        """
        from mmid.formats.npy import NpyRows

        d = self.recording_dir(rec)
        stack, recorded = d / layout.frame_stack(stream), d / layout.recorded_frames(stream)
        if stack.exists():
            return NpyRows(stack, ReleaseCorrupt)
        if not recorded.exists():
            raise ReleaseIncomplete(f"{d}: no {stream} frames ({layout.frame_stack(stream)} or "
                                    f"{layout.recorded_frames(stream)})")
        try:
            import cv2  # noqa: F401 - the recorded JPEG and PNG frames' decoder
        except ModuleNotFoundError as exc:
            raise MissingDependency(f"{recorded}: decoding recorded frames needs OpenCV: pip "
                                    "install opencv-python-headless") from exc
        from mmid.formats.frame_rows import RecordedRows

        meta = d / layout.frame_meta(stream)
        info = json.loads(meta.read_text()).get("camera_info", {}) if meta.exists() else {}
        return RecordedRows(recorded, float(info.get("depth_scale_m") or 0.001), ReleaseCorrupt)


EVENT_COLUMNS = tuple(EVENT_SCHEMA.names)


class EventStore:
    """One camera's events in a recording folder, opened for many windows.

    It holds the Parquet file open and keeps the last two row groups it decoded (consecutive
    windows mostly fall in one): make one per process, never hand one to a forked child, whose
    file handle would be the parent's.
    """

    def __init__(self, rec_dir: Path, camera: str) -> None:
        table = rec_dir / layout.event_table(camera)
        for p in (rec_dir / layout.event_meta(camera), rec_dir / layout.event_index(camera),
                  table):
            if not p.exists():
                raise ReleaseIncomplete(f"{p}: missing; camera {camera!r} has no events here")
        info = json.loads((rec_dir / layout.event_meta(camera)).read_text())
        self.step_us, self.base_us = int(info["index_step_us"]), int(info["index_t0_us"])
        self.index = np.load(rec_dir / layout.event_index(camera), mmap_mode="r")
        self.file = pq.ParquetFile(table)
        meta = self.file.metadata
        self.group_starts = np.cumsum([0] + [meta.row_group(g).num_rows
                                             for g in range(meta.num_row_groups)])
        self._groups: dict[int, dict[str, np.ndarray]] = {}

    def _group(self, g: int) -> dict[str, np.ndarray]:
        if g not in self._groups:
            if len(self._groups) >= 2:
                del self._groups[next(iter(self._groups))]
            t = self.file.read_row_group(g, columns=list(EVENT_COLUMNS))
            self._groups[g] = {c: t.column(c).to_numpy() for c in EVENT_COLUMNS}
        return self._groups[g]

    def window(self, t0_us: int, t1_us: int) -> dict[str, np.ndarray]:
        """Events with ``t0_us <= t < t1_us`` (reference clock): ``t`` int64 µs, ``x``, ``y``
        uint16 pixels, ``p`` uint8 (1 = ON), fresh writable arrays."""
        k0 = int(np.clip((t0_us - self.base_us) // self.step_us, 0, self.index.size - 1))
        k1 = int(np.clip(-(-(t1_us - self.base_us) // self.step_us), 0, self.index.size - 1))
        r0, r1 = int(self.index[k0]), int(self.index[k1])
        starts = self.group_starts
        parts = []
        for g in range(max(int(np.searchsorted(starts, r0, "right")) - 1, 0), starts.size - 1):
            if starts[g] >= r1:
                break
            cols = self._group(g)
            a, b = max(r0 - starts[g], 0), min(r1, starts[g + 1]) - starts[g]
            parts.append({c: v[a:b] for c, v in cols.items()})
        if not parts:  # a stream without events
            empty = self.file.schema_arrow.empty_table()
            return {c: empty.column(c).to_numpy().copy() for c in EVENT_COLUMNS}
        # copies: the arrays handed out never alias the decoded row groups kept here
        cols = {c: np.concatenate([q[c] for q in parts]) for c in EVENT_COLUMNS}
        # the table is sorted by t (mmid verify checks it): the window is one run of rows
        i0, i1 = np.searchsorted(cols["t"], [t0_us, t1_us], side="left")
        return {c: v[i0:i1] for c, v in cols.items()}


def read_sample(path: Path, names: list[str] | None = None) -> dict[str, np.ndarray]:
    """Arrays of a sample file as the release means them (None: all of them): its ``depth`` in
    float32 metres (stored as uint32 steps of 0.1 mm, ``sample_layout.depth_metres``), the
    sparse representations dense again (stored at their ``support``), the others as stored."""
    arrays = _read_members(path, lambda files: stored_members(files, names))
    try:
        return loaded_members(arrays, names)
    except ReleaseCorrupt as exc:
        raise ReleaseCorrupt(f"{path}: {exc}") from None


def read_npz(path: Path, names: list[str] | None = None) -> dict[str, np.ndarray]:
    """Members of a sample .npz, read straight from disk.

    Same result as ``numpy.load(path)[name]``, without zipfile's chunked copies and CRC
    pass, which dominate for the large dense members (a full-resolution EVK4 sample is
    ~34 MB of arrays); a deflated member is inflated (by ISA-L where it is installed) straight
    into its array and its CRC-32 checked, as zipfile does.
    """
    return _read_members(path, lambda members: members if names is None else list(names))


def _read_members(path: Path, pick: Callable[[list[str]], list[str]]) -> dict[str, np.ndarray]:
    """The members ``pick`` chooses from the file's member names, the zip opened once."""
    out: dict[str, np.ndarray] = {}
    with zipfile.ZipFile(path) as zf, open(path, "rb") as f:
        members = [n.removesuffix(".npy") for n in zf.namelist()]
        names = pick(members)
        missing = [m for m in names if m not in members]
        if missing:
            raise ReleaseIncomplete(f"{path}: no member(s) {missing}; it has {members}")
        for name in names:
            info = zf.getinfo(f"{name}.npy")
            f.seek(info.header_offset)
            head = f.read(30)
            n_name, n_extra = struct.unpack("<HH", head[26:30])
            f.seek(info.header_offset + 30 + n_name + n_extra)
            if info.compress_type == zipfile.ZIP_STORED:
                out[name] = _read_npy(f, info, path, name)
            elif info.compress_type == zipfile.ZIP_DEFLATED:
                out[name] = _inflate_npy(f.read(info.compress_size), info, path, name)
            else:
                with zf.open(info) as m:
                    out[name] = np.lib.format.read_array(m, allow_pickle=False)
    return out


def _npy_header(f: BinaryIO, path: Path, name: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """(shape, fortran order, dtype) of the .npy header at the file's position."""
    try:
        version = np.lib.format.read_magic(f)
        read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                else np.lib.format.read_array_header_2_0)
        shape, fortran, dtype = read(f)
    except (ValueError, SyntaxError, tokenize.TokenError) as exc:  # numpy parses the header
        raise ReleaseCorrupt(f"{path}: member {name!r} is not a .npy array ({exc})") from exc
    if dtype.hasobject:
        raise ReleaseCorrupt(f"{path}: member {name!r} holds Python objects, not an array")
    return shape, fortran, dtype


def _check_size(shape: tuple[int, ...], dtype: np.dtype, nbytes: int, path: Path,
                name: str) -> int:
    """The element count of a header that describes exactly ``nbytes`` of data."""
    count = math.prod(shape)
    if dtype.subdtype is not None or any(n < 0 for n in shape) \
            or count * dtype.itemsize != nbytes:
        raise ReleaseCorrupt(f"{path}: member {name!r}: its .npy header ({shape}, {dtype}) "
                             f"does not describe its {nbytes} bytes of data")
    return count


def _read_npy(f: BinaryIO, info: zipfile.ZipInfo, path: Path, name: str) -> np.ndarray:
    """The array of the stored .npy at the file's position."""
    start = f.tell()
    shape, fortran, dtype = _npy_header(f, path, name)
    count = _check_size(shape, dtype, info.file_size - (f.tell() - start), path, name)
    arr = np.fromfile(f, dtype=dtype, count=count)
    if arr.size != count:
        raise ReleaseCorrupt(f"{path}: member {name!r} is truncated")
    return arr.reshape(shape, order="F" if fortran else "C")


# Inflated a chunk at a time into the array: inflating a member into one bytes object and
# copying the array out of it cost two fresh allocations of its size per load, and their page
# faults (new pages zeroed by the kernel) were 60% of an EVK4 sample's load time.
_INFLATE_CHUNK = 1 << 20
_NPY_HEADER_MAX = 1 << 16  # numpy writes headers of a few hundred bytes


def _inflate_npy(raw: bytes, info: zipfile.ZipInfo, path: Path, name: str) -> np.ndarray:
    """The array of a deflated .npy member (``raw``: its deflate stream), CRC-32 checked."""
    d = _inflate.decompressobj(-15)
    try:
        head = d.decompress(raw, _NPY_HEADER_MAX)
        f = io.BytesIO(head)
        try:
            # nothing is allocated before the header is known to describe the member
            shape, fortran, dtype = _npy_header(f, path, name)
            count = _check_size(shape, dtype, info.file_size - f.tell(), path, name)
        except ReleaseCorrupt:
            # the header is not checksummed before it is read: where the CRC-32 of the whole
            # member fails, that is what to report
            whole = head + d.decompress(d.unconsumed_tail) + d.flush()
            if _inflate.crc32(whole) != info.CRC:
                raise ReleaseChecksumMismatch(f"{path}: member {name!r} fails its CRC-32 "
                                              "(corrupt)") from None
            raise
        arr = np.empty(count, dtype)  # writable, as numpy.load's arrays are
        flat = arr.view(np.uint8)
        got = min(len(head) - f.tell(), flat.size)
        flat[:got] = np.frombuffer(head, np.uint8, count=got, offset=f.tell())
        crc = _inflate.crc32(head)
        size = len(head)
        while got < flat.size:
            chunk = d.decompress(d.unconsumed_tail, min(_INFLATE_CHUNK, flat.size - got))
            if not chunk:
                break
            flat[got:got + len(chunk)] = np.frombuffer(chunk, np.uint8)
            got += len(chunk)
            crc = _inflate.crc32(chunk, crc)
            size += len(chunk)
        rest = d.decompress(d.unconsumed_tail) + d.flush()
    except _inflate.error as exc:
        raise ReleaseCorrupt(f"{path}: member {name!r} is corrupt ({exc})") from exc
    size += len(rest)
    if got < flat.size or not d.eof:
        raise ReleaseCorrupt(f"{path}: member {name!r} is truncated")
    if size != info.file_size:
        raise ReleaseCorrupt(f"{path}: member {name!r} is corrupt (inflates to {size} bytes, "
                             f"the zip directory says {info.file_size})")
    if _inflate.crc32(rest, crc) != info.CRC:
        raise ReleaseChecksumMismatch(f"{path}: member {name!r} fails its CRC-32 (corrupt)")
    return arr.reshape(shape, order="F" if fortran else "C")


def open_release(path: str | Path) -> Release:
    """Open a release folder (the one holding ``splits/`` and ``recordings/``)."""
    release = ReleaseLayout(Path(path))
    root = release.root
    if not root.is_dir():
        raise ReleaseIncomplete(f"{root}: no such folder; a release folder holds splits/ and "
                                "recordings/")
    splits = {}
    for s in SPLITS:
        p = release.split_list(s)
        if not p.exists():
            raise ReleaseIncomplete(f"{p}: missing; is {root} a release folder?")
        splits[s] = p.read_text().split()
    return Release(root, splits)
