"""Release samples into tensors: one input modality and the depth, at the model's resolution.

The baseline reads a release through PyTorch datasets: a *source*
``source(split, camera, modality)`` returns a ``torch.utils.data.Dataset`` whose items are
:class:`mmid.dataset.ReleaseDataset`'s (``{"recording": str, "sample": int, camera:
{modality: tensor, "depth": tensor}}``, the input as released, see :data:`MODALITIES`, and the
depth float32 metres, 0 invalid) and whose ``keys`` name each item's recording and sample.
:func:`release_source` is the one onto a release folder (a ``ReleaseDataset``, which checks
every file it reads against ``SHA256SUMS``); tests pass in-memory ones. :func:`load_split`
reads a split through a ``DataLoader`` once, converted and resized (in ``workers`` processes
where asked), and training draws its batches from those tensors: each sample is read once,
not once an epoch, and the unaligned H and Z batches need two orders of the same samples.

Scaling to the generators' [-1, 1] (tanh) range, from the release's documented value ranges:

- depth: ``2 * clip(d, 0, d_max) / d_max - 1``; invalid pixels become -1 (distance 0).
- rgb, Tencode, EROS (uint8): [0, 255]; acc: [-1, 1]; BEHI: [0, 1]; SAE: [0, 1] (the release's
  SAE is already the window-relative time of the latest event, 0 where none);
- the voxel grid, whose range depends on the event counts: divided by the largest absolute
  value over the train split (zero stays zero).

Resizing to the model's resolution: inputs by area averaging, depth by nearest neighbour
(averaging would blend invalid pixels into valid ones).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Subset

from mmid.dataset import ReleaseDataset, open_release
from mmid.errors import ReleaseError
from mmid.formats.release_layout import ReleaseLayout, sample_table
from mmid.progress import Progress

log = logging.getLogger(__name__)

# modality -> (expected ndim of one released sample, channel layout)
MODALITIES: dict[str, str] = {
    "rgb": "hwc",      # (H, W, 3) uint8, RGB reprojected into the event camera
    "acc": "hw",       # (H, W) int8 in {-1, 0, 1}
    "behi": "hw",      # (H, W) uint8
    "sae": "hw",       # (H, W) float32 timestamps
    "tencode": "hwc",  # (H, W, 3) uint8
    "eros": "hw",      # (H, W) uint8
    "voxel": "chw",    # (B, H, W) float32
}

Source = Callable[[str, str, str], Dataset]


def release_source(release_dir: Path) -> Source:
    """The datasets of a release folder: ``ReleaseDataset`` of one camera, the input and depth."""
    def source(split: str, camera: str, modality: str) -> Dataset:
        return ReleaseDataset(release_dir, split, [camera], [modality, "depth"])

    return source


def release_cameras(release_dir: Path) -> list[str]:
    """The event cameras that have samples in every recording of the release."""
    release = open_release(release_dir)
    recs, layout = release.recordings, ReleaseLayout(release.root)
    return [c for c in ("davis", "evk4")
            if recs and all((layout.recording(r) / sample_table(c)).exists() for r in recs)]


def to_chw(modality: str, x: np.ndarray, where: str) -> np.ndarray:
    """A released sample as float32 (C, H, W)."""
    layout = MODALITIES[modality]
    x = np.asarray(x)
    ok = {"hw": x.ndim == 2, "hwc": x.ndim == 3 and x.shape[-1] == 3, "chw": x.ndim == 3}
    if not ok[layout]:
        raise ReleaseError(f"{where}: {modality} has shape {x.shape}, expected layout {layout}")
    x = x.astype(np.float32)
    if not np.all(np.isfinite(x)):
        raise ReleaseError(f"{where}: {modality} holds NaN or infinite values")
    if layout == "hw":
        return x[None]
    if layout == "hwc":
        return np.ascontiguousarray(x.transpose(2, 0, 1))
    return x


def resize_chw(x: np.ndarray, width: int, height: int) -> np.ndarray:
    if x.shape[1:] == (height, width):
        return x
    return np.stack([cv2.resize(c, (width, height), interpolation=cv2.INTER_AREA) for c in x])


def resize_depth(d: np.ndarray, width: int, height: int) -> np.ndarray:
    d = np.nan_to_num(np.asarray(d, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if d.shape == (height, width):
        return d
    return cv2.resize(d, (width, height), interpolation=cv2.INTER_NEAREST)


# Value ranges of the released modalities (the dataset card's); the voxel grid has none.
FIXED_RANGE = {"rgb": (0.0, 255.0), "tencode": (0.0, 255.0), "eros": (0.0, 255.0),
               "acc": (-1.0, 1.0), "behi": (0.0, 1.0), "sae": (0.0, 1.0)}


@dataclass(frozen=True)
class Scaling:
    """How one modality maps to [-1, 1]: ``2 * (x - lo) / (hi - lo) - 1``, clipped."""

    kind: str  # "fixed" (the release's range) or "train" (from the train split)
    lo: float
    hi: float

    def apply(self, x: np.ndarray) -> np.ndarray:
        if self.hi <= self.lo:
            return np.zeros_like(x)
        return np.clip(2.0 * (x - self.lo) / (self.hi - self.lo) - 1.0, -1.0, 1.0)

    def as_dict(self) -> dict:
        return {"kind": self.kind, "lo": self.lo, "hi": self.hi}


def fit_scaling(modality: str, inputs: list[np.ndarray]) -> Scaling:
    """The scaling of one modality, from its train-split samples (float32 (C, H, W) each)."""
    if modality in FIXED_RANGE:
        return Scaling("fixed", *FIXED_RANGE[modality])
    m = max(float(np.abs(x).max()) for x in inputs)
    return Scaling("train", -m, m)


@dataclass
class Split:
    """One split of one modality and camera, at the model's resolution."""

    recordings: list[str]      # per sample
    inputs: list[np.ndarray]   # per sample, float32 (C, H, W) as released (resized)
    depth: np.ndarray          # (N, H, W) float32 metres, 0 invalid

    def __len__(self) -> int:
        return len(self.recordings)

    @property
    def channels(self) -> int:
        return self.inputs[0].shape[0]


class ModelSamples(Dataset):
    """A source's samples as one model takes them: ``(recording, sample, input float32
    (C, H, W), depth float32 (H, W) metres)``, resized, shapes checked."""

    def __init__(self, data: Dataset, split: str, camera: str, modality: str, width: int,
                 height: int) -> None:
        self.data, self.split, self.camera, self.modality = data, split, camera, modality
        self.width, self.height = width, height

    def __len__(self) -> int:
        return len(self.data)

    def __getitem__(self, i: int) -> tuple[str, int, torch.Tensor, torch.Tensor]:
        item = self.data[i]
        rec = str(item["recording"])
        where = (f"split {self.split}, camera {self.camera}, recording {rec}, "
                 f"sample {item['sample']}")
        x = to_chw(self.modality, np.asarray(item[self.camera][self.modality]), where)
        d = np.asarray(item[self.camera]["depth"])
        if d.ndim != 2:
            raise ReleaseError(f"{where}: depth has shape {d.shape}, expected (H, W)")
        return (rec, int(item["sample"]),
                torch.from_numpy(resize_chw(x, self.width, self.height)),
                torch.from_numpy(resize_depth(d, self.width, self.height)))


def load_split(data: Dataset, split: str, camera: str, modality: str, width: int,
               height: int, every: int = 1, workers: int = 0) -> Split:
    """The samples of a split (every ``every``-th of each recording), resized, read through a
    ``DataLoader`` in order; checks shapes and channel counts as it goes."""
    seen: dict[str, int] = {}
    keep = []
    for i, key in enumerate(data.keys):
        k = seen[key.recording] = seen.get(key.recording, -1) + 1
        if k % every == 0:
            keep.append(i)
    loader = DataLoader(Subset(ModelSamples(data, split, camera, modality, width, height), keep),
                        batch_size=None, num_workers=workers)
    recs: list[str] = []
    inputs: list[np.ndarray] = []
    depths: list[np.ndarray] = []
    progress = Progress(f"{camera}/{modality}: {split} samples", total=len(keep), logger=log)
    for rec, sample, x, d in loader:
        if inputs and x.shape[0] != inputs[0].shape[0]:
            raise ReleaseError(f"split {split}, camera {camera}, recording {rec}, sample "
                               f"{sample}: {modality} has {x.shape[0]} channels, earlier "
                               f"samples {inputs[0].shape[0]}")
        recs.append(rec)
        # copies: a worker's tensor is shared memory held by an open file descriptor, and a
        # split's thousands of them would exhaust the process's descriptors
        inputs.append(x.numpy().copy())
        depths.append(d.numpy().copy())
        progress.update()
    progress.close()
    depth = np.stack(depths) if depths else np.zeros((0, height, width), np.float32)
    return Split(recs, inputs, depth)


def input_tensor(split: Split, scaling: Scaling) -> torch.Tensor:
    """(N, C, H, W) float32 in [-1, 1]."""
    return torch.from_numpy(np.stack([scaling.apply(x) for x in split.inputs])
                            .astype(np.float32))


def depth_tensor(depth_m: np.ndarray, d_max: float) -> torch.Tensor:
    """(N, 1, H, W) float32 in [-1, 1] from metres."""
    n = np.clip(depth_m, 0.0, d_max) / d_max
    return torch.from_numpy((2.0 * n - 1.0).astype(np.float32)[:, None])


def depth_from_output(y: torch.Tensor, d_max: float) -> np.ndarray:
    """Generator output (N, 1, H, W) in [-1, 1] back to metres (N, H, W)."""
    return ((y[:, 0].detach().cpu().numpy().astype(np.float64) + 1.0) * 0.5 * d_max) \
        .astype(np.float32)
