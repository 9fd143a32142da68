"""The aligned directory (``work/{rec}/aligned/``): what reproject writes, render and export read.

Per event camera ``{cam}/``:
- ``depth.npy``: ``(N, H, W)`` float32 metres in the camera's frame, 0 = invalid;
- ``rgb.npy``: ``(N, H, W, 3)`` uint8 colour sampled at those depths, 0 where no source pixel;
- ``samples.parquet``: one row a sample, ``SAMPLE_COLUMNS``: ``sample``, ``t_ref`` (µs,
  reference clock), ``t_cam`` (µs, the camera's clock), ``depth_frame`` and ``rgb_frame``
  (ingest frame indices, -1 where none), ``valid_fraction``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SAMPLE_COLUMNS = ("sample", "t_ref", "t_cam", "depth_frame", "rgb_frame", "valid_fraction")
DEPTH, RGB, SAMPLES = "depth.npy", "rgb.npy", "samples.parquet"


@dataclass(frozen=True)
class AlignedLayout:
    """The paths of one recording's aligned directory ``root``."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    def camera_dir(self, cam: str) -> Path:
        return self.root / cam

    def depth(self, cam: str) -> Path:
        return self.root / cam / DEPTH

    def rgb(self, cam: str) -> Path:
        return self.root / cam / RGB

    def samples(self, cam: str) -> Path:
        return self.root / cam / SAMPLES
