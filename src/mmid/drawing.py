"""Image figures drawn with OpenCV: text bars, panels side by side, PNG written atomically.

The QA figures that are images (representation previews, calibration overlays) are drawn
here rather than with matplotlib, whose import and layout cost more CPU than the stage's
own work at the cameras' native resolutions.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mmid.errors import MmidError
from mmid.formats.files import atomic_path

BLACK = (0, 0, 0)
GAP_PX = 4


def text_bar(width: int, text: str, height: int = 22, scale: float = 0.45,
             color: tuple[int, int, int] = BLACK) -> np.ndarray:
    """A white RGB bar ``width`` wide with ``text`` on it (cut where it runs past the edge)."""
    bar = np.full((height, width, 3), 255, np.uint8)
    cv2.putText(bar, text, (4, height - 6), cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1,
                cv2.LINE_AA)
    return bar


def text_lines(width: int, text: str, height: int = 20, scale: float = 0.4,
               color: tuple[int, int, int] = BLACK) -> np.ndarray:
    """``text`` on as many stacked ``text_bar`` rows as it needs to fit ``width``, broken
    between words (a word longer than a row is cut)."""
    rows, line = [], ""
    for word in text.split():
        trial = f"{line} {word}".strip()
        (w, _), _ = cv2.getTextSize(trial, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        if line and w > width - 8:
            rows.append(line)
            line = word
        else:
            line = trial
    rows.append(line)
    return np.vstack([text_bar(width, r, height, scale, color) for r in rows])


def side_by_side(panels: list[np.ndarray]) -> np.ndarray:
    """RGB panels of one height in a row, a white gap between them."""
    if not panels:
        raise ValueError("side_by_side needs at least one panel")
    h = panels[0].shape[0]
    gap = np.full((h, GAP_PX, 3), 255, np.uint8)
    row: list[np.ndarray] = []
    for p in panels:
        row += [p, gap]
    return np.hstack(row[:-1])


def resized(img: np.ndarray, width: int) -> np.ndarray:
    """``img`` scaled to ``width`` (area averaging), aspect kept."""
    h = max(1, round(img.shape[0] * width / img.shape[1]))
    return cv2.resize(np.ascontiguousarray(img), (width, h), interpolation=cv2.INTER_AREA)


def write_png(path: Path, rgb: np.ndarray) -> None:
    """An RGB uint8 image as a PNG, moved into place only when complete."""
    ok, png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise MmidError(f"{path}: OpenCV could not encode the figure")
    with atomic_path(path) as tmp:
        tmp.write_bytes(png.tobytes())
