"""The windows: half-open ``[t_start, t_end)``, one per sample, and the events each holds.

A sample's window ends at its depth time mapped into the camera's clock (``t_end``) and is
``L`` long: the configured length or one depth period (:func:`window_length`). Windows of
consecutive samples may overlap or leave gaps; their ends never go back.
"""

from __future__ import annotations

import numpy as np

from mmid.errors import ConfigError, RenderInputError


def check_window(t_start: int, t_end: int) -> None:
    """Raise RenderInputError unless the window ``[t_start, t_end)`` holds a time."""
    if not t_end > t_start:
        raise RenderInputError(f"window [{t_start}, {t_end}) is empty: t_end must exceed "
                               "t_start")


def window_slice(t: np.ndarray, t_start: int, t_end: int) -> slice:
    """The positions of sorted ``t`` inside the half-open window ``[t_start, t_end)``."""
    a = int(np.searchsorted(t, t_start, side="left"))
    b = int(np.searchsorted(t, t_end, side="left"))
    return slice(a, max(a, b))


def window_ends(t_end: np.ndarray, cam: str = "") -> np.ndarray:
    """The window ends as int64, checked never to go back (RenderInputError names the sample)."""
    t_end = np.asarray(t_end, dtype=np.int64)
    if np.any(np.diff(t_end) < 0):
        i = int(np.flatnonzero(np.diff(t_end) < 0)[0]) + 1
        raise RenderInputError(f"{cam}: sample {i}: window end {int(t_end[i])} is before the "
                               f"previous one {int(t_end[i - 1])}")
    return t_end


def window_length(t_ref: np.ndarray, window_us: int | None, where: str) -> int:
    """The window length: as configured, or one depth period (median step of ``t_ref``)."""
    if window_us is not None:
        return int(window_us)
    steps = np.diff(np.asarray(t_ref, dtype=np.int64))
    if steps.size == 0:
        raise ConfigError(f"{where}: fewer than two depth frames, so no depth period to use as "
                          "the window length; set render.window_us")
    period = int(np.rint(np.median(steps)))
    if period <= 0:
        raise RenderInputError(f"{where}: median depth frame step is {period} us")
    return period


