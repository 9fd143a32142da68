"""The buffers of one sensor's windowed representations, reused from window to window."""

from __future__ import annotations

import numpy as np

from mmid.errors import ConfigError, RenderInputError
from mmid.render.events import T_MIN, check_events
from mmid.render.kernels import (
    _ACC,
    _BEHI,
    _SAE,
    _SPARSE,
    _TENC,
    _VOX,
    _ZERO_VOX,
    _clear_kernel,
    _window_kernel,
)


class WindowScratch:
    """Per-pixel scratch and output buffers of one sensor, reused from window to window."""

    def __init__(self, width: int, height: int, reprs: tuple[str, ...] | list[str],
                 bins: int = 5) -> None:
        if bins < 1:
            raise ConfigError(f"voxel grid needs at least 1 bin, got {bins}")
        self.width, self.height, self.bins = width, height, bins
        self.flags = 0
        shape = (height, width)

        def buf(name: str, bit: int, dims: tuple[int, ...], dtype: type) -> np.ndarray:
            if name in reprs:
                self.flags |= bit
                return np.zeros(dims, dtype=dtype)
            return np.zeros((0,) * len(dims), dtype=dtype)

        self.acc = buf("acc", _ACC, shape, np.int8)
        self.sae = buf("sae", _SAE, shape, np.float32)
        self.behi = buf("behi", _BEHI, shape, np.uint8)
        self.tencode = buf("tencode", _TENC, (height, width, 3), np.uint8)
        self.voxel = buf("voxel", _VOX, (bins, height, width), np.float32)
        self._last_needed = bool(self.flags & (_SAE | _BEHI | _TENC))
        self._alloc_scratch(np.int32)
        self._clean = True  # all outputs zero
        self._touched: tuple[np.ndarray, np.ndarray] | None = None  # (x, y) of a sparse fill

    def _alloc_scratch(self, dtype: type) -> None:
        """The per-pixel scratch: latest-event codes and polarity sums, only those needed.

        Both needed: interleaved in one buffer (one cache line per event for both); one of
        them: a plain array (the smaller footprint keeps more of it in cache).
        """
        shape = (self.height, self.width)
        acc = bool(self.flags & _ACC)
        # acc alone still needs the codes when a window is sparse (they mark touched pixels),
        # but only then: those are allocated on first use.
        if acc and self._last_needed:
            both = np.empty((self.height, self.width, 2), dtype=dtype)
            both[..., 0] = -1
            both[..., 1] = 0
            self._code, self._count = both[..., 0], both[..., 1]
            return
        self._code = (np.full(shape, -1, dtype=dtype) if self._last_needed
                      else np.zeros((0, 0), dtype=dtype))
        self._count = np.zeros(shape if acc else (0, 0), dtype=dtype)

    def render(self, x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
               t_start: int, t_end: int, checked: bool = True,
               t_prev: int = T_MIN) -> None:
        """Fill the buffers from canonical events of exactly one window.

        ``checked=False``: the events are checked while they are read (``t_prev``: the time of
        the event before them) and the first bad one raises :class:`EventError`, the buffers
        then reset to their state between windows.
        """
        if t.size >= 2**31:
            raise RenderInputError(f"{t.size} events in one window: at most 2**31 - 1 "
                                   "per call")
        # Codes 2 (t - t_start) + on fit int32 for windows under 2**30 us (about 18 minutes).
        if t_end - t_start >= 2**30 and self._code.dtype != np.int64:
            self._alloc_scratch(np.int64)
        # Few events: clear what the last window touched and write only touched pixels, so a
        # window costs in proportion to its events, not to the sensor size.
        sparse = 4 * t.size < self.width * self.height
        if sparse and not self._clean:
            if self._touched is not None:
                _clear_kernel(*self._touched, self.flags, self.acc, self.sae, self.behi,
                              self.tencode, self.voxel)
            else:
                for a in self.outputs().values():
                    a.fill(0)
        flags = self.flags | (_SPARSE if sparse else 0) | (0 if self._clean else _ZERO_VOX)
        if sparse and self.flags & _ACC and not self._last_needed and self._code.size == 0:
            self._code = np.full((self.height, self.width), -1, dtype=self._count.dtype)
        bad = _window_kernel(x, y, t, p, np.int64(t_start), np.int64(t_end), flags, self._code,
                             self._count, self.acc, self.sae, self.behi, self.tencode,
                             self.voxel, self.width, self.height, not checked,
                             np.int64(t_prev))
        self._clean = False
        self._touched = (x, y) if sparse else None
        if bad >= 0:
            self._reset()
            check_events(x, y, t, p, self.width, self.height, t_prev)
            raise AssertionError(f"window kernel stopped at event {bad}, which checks clean")

    def _reset(self) -> None:
        """Back to the state between windows after a window was abandoned half-way."""
        self._code.fill(-1)
        self._count.fill(0)
        for a in self.outputs().values():
            a.fill(0)
        self._clean = True
        self._touched = None

    @property
    def last(self) -> np.ndarray:
        """Per-pixel scratch: the latest event, ``2 (t - t_start) + on`` (-1 between windows)."""
        return self._code

    @property
    def count(self) -> np.ndarray:
        """Per-pixel scratch: polarity sum (0 between windows)."""
        return self._count

    def outputs(self) -> dict[str, np.ndarray]:
        names = {"acc": _ACC, "sae": _SAE, "behi": _BEHI, "tencode": _TENC, "voxel": _VOX}
        return {n: getattr(self, n) for n, bit in names.items() if self.flags & bit}
