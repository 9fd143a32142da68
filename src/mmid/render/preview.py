"""Previews: one sample's representations side by side, as the dataset paper's Fig. 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmid import drawing
from mmid.formats.sample_layout import REPRESENTATIONS, load_sample, sample_file_name

_PREVIEW_WIDTH = 320  # pixels per panel
_PREVIEW_LABELS = {"acc": "Acc. polarity", "sae": "SAE", "behi": "BEHI", "tencode": "Tencode",
                   "eros": "EROS", "voxel": "Voxel grid (sum of bins)"}


def _diverging(v: np.ndarray, scale: float) -> np.ndarray:
    """Blue (-scale) through white (0) to red (+scale), RGB uint8: matplotlib's 'bwr'."""
    a = np.clip(v / (scale or 1.0), -1.0, 1.0)[..., None]
    white = np.ones(3, np.float32)
    rgb = np.where(a < 0, white + a * np.array([1, 1, 0], np.float32),
                   white - a * np.array([0, 1, 1], np.float32))
    return (255 * rgb + 0.5).astype(np.uint8)


def preview_panel(name: str, frame: np.ndarray) -> np.ndarray:
    """One representation as an RGB uint8 image, coloured as the dataset paper shows it."""
    import cv2

    if name == "acc":
        return _diverging(frame.astype(np.float32), 1.0)
    if name == "voxel":
        total = frame.sum(axis=0, dtype=np.float32)
        return _diverging(total, float(np.abs(total).max()))
    if name == "sae":
        grey = (255 * np.clip(frame, 0, 1) + 0.5).astype(np.uint8)
        return cv2.applyColorMap(grey, cv2.COLORMAP_VIRIDIS)[..., ::-1]
    if name == "tencode":
        return frame
    grey = (frame * 255).astype(np.uint8) if name == "behi" else frame.astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


def write_preview(path: Path, frames: dict[str, np.ndarray], title: str) -> None:
    """One sample's representations side by side (as the dataset paper's Fig. 1), a PNG.

    Drawn with OpenCV, not matplotlib: the figure library's import and layout were a fifth
    of a recording's render at the EVK4's resolution.
    """
    panels = []
    for name in (r for r in REPRESENTATIONS if r in frames):
        img = drawing.resized(preview_panel(name, frames[name]), _PREVIEW_WIDTH)
        panels.append(np.vstack([drawing.text_bar(_PREVIEW_WIDTH, _PREVIEW_LABELS[name]), img,
                                 np.full((4, _PREVIEW_WIDTH, 3), 255, np.uint8)]))
    body = (drawing.side_by_side(panels) if panels
            else np.full((26, _PREVIEW_WIDTH, 3), 255, np.uint8))
    drawing.write_png(path, np.vstack([drawing.text_bar(body.shape[1], title, 24, 0.5), body]))


def preview_frames(cam_dir: Path, reprs: list[str], i: int) -> dict[str, np.ndarray]:
    """The representations ``reprs`` of sample ``i``, read back from its file."""
    return load_sample(cam_dir / sample_file_name(i), reprs)
