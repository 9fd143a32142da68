"""A release as a PyTorch ``Dataset``: one split, the cameras and modalities asked for, as tensors.

    ds = ReleaseDataset("release/0.1.0", "train", ["davis"], ["depth", "voxel", "events"])
    loader = DataLoader(ds, batch_size=8, shuffle=True, num_workers=2, collate_fn=collate)

Item ``i`` is one sample (one depth time) of the split, in recording, then sample order
(``ds.keys[i]``): ``{"recording": str, "sample": int, "t_ref_us": int, camera: {modality:
tensor}}`` for each camera asked for. The tensors are the released arrays in their stored
dtypes, dense: the depth, stored as uint32 steps of 0.1 mm, comes in float32 metres, and the
sparse representations, stored at their support, come as whole frames (``samples/{cam}.json``
lists every member's stored dtype and shape; ``H, W`` is the camera's resolution, ``B`` its
voxel bins):

========  =========  ===========  ============================================================
modality  dtype      shape        values
========  =========  ===========  ============================================================
depth     float32    (H, W)       metres along the camera's optical axis, 0 = invalid
rgb       uint8      (H, W, 3)    RGB reprojected into the camera, 0 where no colour pixel fell
acc       int8       (H, W)       sign of the window's polarity sum, in {-1, 0, 1}
sae       float32    (H, W)       (t_latest - t_start) / window_us in [0, 1), 0 = no event
behi      uint8      (H, W)       1 where an event fell in the window, else 0
tencode   uint8      (H, W, 3)    RGB: ON (0, G, 255), OFF (255, G, 0), G = 255 (t_end -
                                  t_latest) / window_us
eros      uint8      (H, W)       EROS surface just before the window's end
voxel     float32    (B, H, W)    E2VID voxel grid of the window, not normalized
events    dict       (N,) each    the raw events of ``[t_ref_us - window_us, t_ref_us)``:
                                  ``t`` int64 µs (reference clock), ``x``, ``y`` uint16
                                  pixels, ``p`` uint8 (1 = ON); N varies from sample to sample
========  =========  ===========  ============================================================

The exact definitions are ``mmid.formats.sample_layout.CONVENTIONS``; a float member that the
release stored in another float dtype (``export.dtypes``) comes in that dtype. The events'
window is the render window, up to the camera clock's drift over one window (microseconds).
``collate`` batches items: every tensor stacked as ``default_collate`` does, the events of a
batch concatenated with a ``batch`` column (int64, the item's position in the batch).

Bad input is refused when the dataset is made, naming what is wrong: a path that is not a
release (``ReleaseIncomplete``), a split, camera or modality it does not have
(``ReleaseSelectionError``), and, with ``verify=True`` (the default), any file the dataset reads
whose bytes fail ``SHA256SUMS`` (``ReleaseChecksumMismatch``; each file is hashed once per
process). Worker-safe: the dataset holds names and small index arrays; the event tables are
opened on first use in each process, so ``DataLoader`` workers never share a file handle, and
the same index gives the same bytes whatever the worker count.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow.parquet as pq
import torch
from torch.utils.data import Dataset, default_collate

from mmid.dataset.reader import EVENT_COLUMNS, EventStore, open_release, read_sample
from mmid.dataset.verify import check_listed
from mmid.errors import ReleaseCorrupt, ReleaseIncomplete, ReleaseSelectionError
from mmid.formats import release_layout as layout
from mmid.formats.release_layout import SPLITS
from mmid.formats.sample_layout import ALIGNED_DTYPES, REPRESENTATIONS
from mmid.progress import Progress

log = logging.getLogger(__name__)

EVENTS = "events"  # the raw events of a sample's window, beside the sample file's members
MODALITIES = (*ALIGNED_DTYPES, *REPRESENTATIONS, EVENTS)
BATCH = "batch"  # collate's column: which item of the batch an event belongs to


class SampleKey(NamedTuple):
    """Which sample an item is: its recording, sample number (file ``{sample:06d}.npz``) and
    depth time (reference clock, µs)."""

    recording: str
    sample: int
    t_ref_us: int


def _unique(what: str, names: Sequence[str], root: Path) -> list[str]:
    names = [names] if isinstance(names, str) else list(names)
    if not names or len(set(names)) != len(names):
        raise ReleaseSelectionError(f"{root}: {what} must be a non-empty list of distinct names, "
                                    f"not {names!r}")
    return names


class ReleaseDataset(Dataset):
    """One split of a release folder (see the module's docstring for the items)."""

    def __init__(self, root: str | Path, split: str, cameras: Sequence[str],
                 modalities: Sequence[str], *, verify: bool = True) -> None:
        release = open_release(root)
        self.root = release.root
        if split not in SPLITS:
            raise ReleaseSelectionError(f"{self.root}: no split {split!r}; a release has "
                                        f"{', '.join(SPLITS)}")
        self.split = split
        self.cameras = _unique("cameras", cameras, self.root)
        self.modalities = _unique("modalities", modalities, self.root)
        unknown = [m for m in self.modalities if m not in MODALITIES]
        if unknown:
            raise ReleaseSelectionError(f"{self.root}: unknown modality {unknown[0]!r}; choose "
                                        f"from {', '.join(MODALITIES)}")
        have = sorted({p.stem for rec in release.recordings
                       for p in release.recording_dir(rec).glob(layout.SAMPLE_META_GLOB)})
        for cam in self.cameras:
            if cam not in have:
                raise ReleaseSelectionError(f"{self.root}: no camera {cam!r} in the release "
                                            f"(it has samples of {', '.join(have) or 'none'})")
        self._members = [m for m in self.modalities if m != EVENTS]
        recs = release.splits[split]
        self._rec_dirs = {rec: release.recording_dir(rec) for rec in recs}

        tables = [layout.split_list(split)] + [
            f"{layout.recording_dir(rec)}/{name}" for rec in recs for cam in self.cameras
            for name in (layout.sample_meta(cam), layout.sample_table(cam))]
        if verify:  # the small files first: they are read to know which others to check
            self._check(tables)
        self._windows: dict[tuple[str, str], int] = {}
        keys: list[SampleKey] = []
        for rec in recs:
            keys += self._recording_keys(rec)
        self.keys = keys
        if verify:
            self._check([f"{layout.recording_dir(k.recording)}/"
                         f"{layout.sample_file(cam, k.sample)}"
                         for k in keys for cam in self.cameras] + [
                f"{layout.recording_dir(rec)}/{name}" for rec in recs for cam in self.cameras
                if EVENTS in self.modalities for name in (
                    layout.event_meta(cam), layout.event_index(cam), layout.event_table(cam))])
        self._pid: int | None = None
        self._stores: dict[tuple[str, str], EventStore] = {}

    def _check(self, rels: list[str]) -> None:
        progress = Progress(f"{self.root} {self.split}: files checked against SHA256SUMS",
                            total=len(rels), logger=log)
        if check_listed(self.root, rels, progress):  # silent where all matched before
            progress.close()

    def _recording_keys(self, rec: str) -> list[SampleKey]:
        """The samples of one recording, checked to hold every member asked for."""
        rec_dir = self._rec_dirs[rec]
        seen: tuple[str, np.ndarray, np.ndarray] | None = None
        for cam in self.cameras:
            meta, table = rec_dir / layout.sample_meta(cam), rec_dir / layout.sample_table(cam)
            if not meta.exists() or not table.exists():
                raise ReleaseIncomplete(f"{rec_dir}: recording {rec} of split {self.split} has "
                                        f"no samples of camera {cam!r} ({layout.sample_meta(cam)})")
            try:
                desc = json.loads(meta.read_text())
                members = list(desc["members"])
                if EVENTS in self.modalities:
                    self._windows[(rec, cam)] = int(desc["render"]["window_us"])
            except (ValueError, KeyError, TypeError) as exc:
                raise ReleaseCorrupt(f"{meta}: not a sample description ({exc!r})") from exc
            lacking = [m for m in self._members if m not in members]
            if lacking:
                raise ReleaseSelectionError(f"{meta}: camera {cam}'s samples hold no "
                                            f"{', '.join(lacking)} (they hold "
                                            f"{', '.join(members)})")
            try:
                t = pq.ParquetFile(table).read(columns=["sample", "t_ref"])
                sample = t.column("sample").to_numpy().astype(np.int64)
                t_ref = t.column("t_ref").to_numpy().astype(np.int64)
            except Exception as exc:  # pyarrow raises several types for a damaged file
                raise ReleaseCorrupt(f"{table}: not a readable sample table ({exc})") from exc
            if seen is not None and not (np.array_equal(seen[1], sample)
                                         and np.array_equal(seen[2], t_ref)):
                raise ReleaseCorrupt(f"{rec_dir}: cameras {seen[0]} and {cam} list other "
                                     f"samples ({layout.sample_table(cam)})")
            seen = (cam, sample, t_ref)
        return [SampleKey(rec, int(i), int(t)) for i, t in zip(seen[1], seen[2], strict=True)]

    def __len__(self) -> int:
        return len(self.keys)

    def _events(self, rec: str, cam: str) -> EventStore:
        # Opened here, on first use in this process: never inherited from the parent of a
        # forked DataLoader worker, never pickled to a spawned one.
        if self._pid != os.getpid():
            self._pid, self._stores = os.getpid(), {}
        if (rec, cam) not in self._stores:
            self._stores[(rec, cam)] = EventStore(self._rec_dirs[rec], cam)
        return self._stores[(rec, cam)]

    def __getitem__(self, i: int) -> dict:
        key = self.keys[i]
        item: dict = {"recording": key.recording, "sample": key.sample,
                      "t_ref_us": key.t_ref_us}
        rec_dir = self._rec_dirs[key.recording]
        for cam in self.cameras:
            arrays = (read_sample(rec_dir / layout.sample_file(cam, key.sample), self._members)
                      if self._members else {})
            out: dict = {}
            for m in self.modalities:
                if m == EVENTS:
                    w = self._windows[(key.recording, cam)]
                    ev = self._events(key.recording, cam).window(key.t_ref_us - w, key.t_ref_us)
                    out[m] = {c: torch.from_numpy(ev[c]) for c in EVENT_COLUMNS}
                else:
                    out[m] = torch.from_numpy(arrays[m])
            item[cam] = out
        return item

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_pid": None, "_stores": {}}

    def __repr__(self) -> str:
        return (f"ReleaseDataset({str(self.root)!r}, {self.split!r}, {self.cameras!r}, "
                f"{self.modalities!r}): {len(self)} samples")


def collate(items: list[dict]) -> dict:
    """A batch of :class:`ReleaseDataset` items: tensors stacked (``default_collate``), each
    camera's events concatenated with a ``batch`` column (int64: the item they came from)."""
    with_events = [k for k, v in items[0].items() if isinstance(v, dict) and EVENTS in v]
    rest = [{k: ({m: t for m, t in v.items() if m != EVENTS} if k in with_events else v)
             for k, v in it.items()} for it in items]
    out = default_collate(rest)
    for cam in with_events:
        evs = [it[cam][EVENTS] for it in items]
        counts = torch.tensor([len(e["t"]) for e in evs], dtype=torch.int64)
        batch = {c: torch.cat([e[c] for e in evs]) for c in EVENT_COLUMNS}
        batch[BATCH] = torch.repeat_interleave(torch.arange(len(evs)), counts)
        out[cam][EVENTS] = batch
    return out
