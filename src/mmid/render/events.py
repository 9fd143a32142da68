"""The events every representation takes, and their checks.

Events of one sensor are four equal-length 1-D arrays: ``t`` sorted (non-decreasing, integer
microseconds), ``x``/``y`` pixel coordinates inside the sensor and ``p`` the polarity as 0/1,
-1/+1 or bool (ON = 1 / +1 / True). Inputs are never modified. The kernels read them as
contiguous uint16, uint16, int64 and uint8 0/1 arrays (:func:`canonical_events`).
Coordinates outside the sensor, times that go back, or polarities other than those raise
:class:`EventError` naming the offending event's position.
"""

from __future__ import annotations

import numpy as np

from mmid.errors import RenderInputError
from mmid.render.kernels import _check_kernel

# The time before any event: no event steps back from it.
T_MIN = np.iinfo(np.int64).min


class EventError(RenderInputError):
    """Events that break the contract: outside the sensor, out of time order, bad polarity."""


def check_coord(a: np.ndarray, size: int, name: str) -> np.ndarray:
    """Integer coordinates ``name`` as uint16, checked to lie in [0, size) (uint16 arrays pass
    through unchecked and uncopied: the kernels check those as they read them)."""
    a = np.asarray(a)
    if a.dtype == np.uint16:
        return np.ascontiguousarray(a)
    if a.dtype.kind not in "iu":
        raise EventError(f"{name} must be an integer array, got dtype {a.dtype}")
    bad = np.flatnonzero((a < 0) | (a >= size))
    if bad.size:
        i = int(bad[0])
        raise EventError(f"event {i}: {name}={int(a[i])} is outside the sensor "
                         f"({name} must be in [0, {size - 1}])")
    return a.astype(np.uint16)


def _check_polarity(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p)
    if p.dtype == np.bool_:
        return np.ascontiguousarray(p).view(np.uint8)
    if p.dtype == np.uint8:
        return np.ascontiguousarray(p)  # values above 1 are caught by the check kernel
    if p.dtype.kind not in "iu":
        raise EventError(f"polarity must be 0/1, -1/+1 or bool, got dtype {p.dtype}")
    bad = np.flatnonzero((p < -1) | (p > 1))
    if bad.size:
        i = int(bad[0])
        raise EventError(f"event {i}: polarity {int(p[i])} is not 0/1, -1/+1 or bool")
    return (p > 0).view(np.uint8)


def canonical_events(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
                     width: int, height: int) -> tuple[np.ndarray, ...]:
    """Check events and return them as contiguous (uint16, uint16, int64, uint8 0/1) arrays.

    Arrays already in those dtypes are passed through without a copy (never written to).
    """
    xs, ys, ts, ps = canonical_dtypes(x, y, t, p, width, height)
    check_events(xs, ys, ts, ps, width, height)
    return xs, ys, ts, ps


def canonical_dtypes(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
                     width: int, height: int) -> tuple[np.ndarray, ...]:
    """``canonical_events`` without the final check of the canonical arrays (the values a
    conversion could lose are checked here)."""
    if not (0 < width <= 65535 and 0 < height <= 65535):
        raise RenderInputError(f"sensor size {width}x{height} is not in 1..65535")
    arrays = [np.asarray(a) for a in (x, y, t, p)]
    if any(a.ndim != 1 for a in arrays) or len({a.size for a in arrays}) != 1:
        raise EventError("x, y, t, p must be 1-D arrays of one length, got shapes "
                         + ", ".join(str(a.shape) for a in arrays))
    xs = check_coord(arrays[0], width, "x")
    ys = check_coord(arrays[1], height, "y")
    if arrays[2].dtype.kind not in "iu":
        raise EventError(f"t must be integer microseconds, got dtype {arrays[2].dtype}")
    ts = np.ascontiguousarray(arrays[2], dtype=np.int64)
    ps = _check_polarity(arrays[3])
    return xs, ys, ts, ps


def check_events(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray, width: int,
                 height: int, t_prev: int = T_MIN, where: str = "event", offset: int = 0) -> None:
    """Raise :class:`EventError` for the first bad event of canonical arrays.

    ``where`` and ``offset`` shape the message (``"events/evk4.parquet row"``, the global row
    of element 0); ``t_prev`` is the time of the event before element 0, so chunked checks
    also catch a step back across a chunk boundary.
    """
    code, i = _check_kernel(x, y, t, p, width, height, t_prev)
    if code == 0:
        return
    at = f"{where} {offset + i}"
    if code == 1:
        raise EventError(f"{at}: x={int(x[i])} is outside the {width}x{height} sensor")
    if code == 2:
        raise EventError(f"{at}: y={int(y[i])} is outside the {width}x{height} sensor")
    if code == 3:
        before = int(t[i - 1]) if i > 0 else int(t_prev)
        raise EventError(f"{at}: t={int(t[i])} goes back in time (previous event t={before})")
    raise EventError(f"{at}: polarity {int(p[i])} is not 0/1, -1/+1 or bool")
