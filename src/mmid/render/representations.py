"""Event representations: pure functions from event arrays (x, y, t, p) to dense arrays.

Every function takes the events of one sensor as four equal-length 1-D arrays, ``t`` sorted
(non-decreasing, integer microseconds), ``x``/``y`` pixel coordinates inside the sensor and
``p`` the polarity as 0/1, -1/+1 or bool (ON = 1 / +1 / True). Inputs are never modified.
Coordinates outside the sensor, times that go back, or polarities other than those raise
:class:`EventError` naming the offending event's position.

Windows are half-open, ``[t_start, t_end)``; events outside are ignored. The conventions,
exactly as computed:

- ``accumulated_polarity``: int8, ``sign(sum(+1 for ON, -1 for OFF))`` per pixel, in {-1,0,1}.
- ``sae``: float32, ``(t - t_start) / (t_end - t_start)`` of the latest event at the pixel,
  in [0, 1); empty pixels are 0 (so an event exactly at ``t_start`` reads like an empty pixel).
- ``behi``: uint8, 1 where any event fell in the window, else 0.
- ``tencode``: uint8 ``(H, W, 3)`` in RGB order. ON gives (0, G, 255), OFF (255, G, 0), with
  ``G = 255 (t_max - t) / (t_max - t_min)``, ``t_min = t_start``, ``t_max = t_end``, rounded
  half up in exact integer arithmetic, so G is in [0, 255] and the oldest events are
  brightest; empty pixels are (0, 0, 0), which no event produces (R or B is 255).
- "Latest event" (SAE, Tencode): the largest ``t``; among events with the same pixel and the
  same ``t``, the one that comes last in the arrays.
- ``voxel_grid``: float32 ``(B, H, W)``, identical to ``events_to_voxel_grid`` of the
  E2VID/E2Depth code: ``t* = (B - 1)(t - t0) / dT`` with ``t0`` and ``t0 + dT`` the first and
  last event of the window (``dT = 1`` when it is 0), each event adds ``p (1 - frac(t*))`` to
  bin ``floor(t*)`` and ``p frac(t*)`` to the next bin (dropped past the last bin), ``p`` in
  -1/+1, accumulated in the same order as that code (all left shares, then all right shares,
  each float64 sum rounded to float32). An empty window gives zeros (E2VID fails there).
  ``normalize_voxel_grid`` is the separate, optional normalization.
- EROS (``mmid.render.eros``: :class:`ErosSurface`, :func:`eros`): as in the authors'
  implementation (robotology/event-driven, ``EROS::update``): each event multiplies the ``k x k`` square
  centred on it (clipped at the sensor border, the event's own pixel included) by
  ``d = p ** (1 / k)`` and then sets its own pixel to 255. ``k`` is the side of the square
  (odd; the half-width is ``k // 2``); the dataset paper calls it a "radius" but uses the same
  ``k`` in ``d = p^(1/k)``, as the code does. State is float64 from 0 (the authors' code keeps
  8-bit state; the dataset specifies float64) and the frame is the state rounded half to
  even to uint8. A value that decays to 0.5 or below is set to 0: it rounds to 0 and only decays
  further, so no frame changes (the state differs from a plain float64 loop only there).
"""

from __future__ import annotations

import numpy as np

from mmid.errors import ConfigError
from mmid.render.events import T_MIN, EventError, canonical_dtypes, check_events
from mmid.render.kernels import _check_kernel, _vox_planes, _voxel_runs
from mmid.render.scratch import WindowScratch
from mmid.render.windows import check_window, window_slice


def _one(name: str, x, y, t, p, width, height, t_start, t_end, bins=5) -> np.ndarray:
    check_window(t_start, t_end)
    xs, ys, ts, ps = canonical_dtypes(x, y, t, p, width, height)
    w = window_slice(ts, t_start, t_end)
    # The window's events are checked by the kernel as it reads them; the rest here, in
    # order, so the first bad event of the arrays is the one named.
    a, b = w.start, w.stop
    check_events(xs[:a], ys[:a], ts[:a], ps[:a], width, height)
    scratch = WindowScratch(width, height, (name,), bins)
    try:
        scratch.render(xs[w], ys[w], ts[w], ps[w], t_start, t_end, checked=False,
                       t_prev=int(ts[a - 1]) if a > 0 else T_MIN)
    except EventError:
        check_events(xs, ys, ts, ps, width, height)  # names the event by its global position
        raise
    check_events(xs[b:], ys[b:], ts[b:], ps[b:], width, height,
                 t_prev=int(ts[b - 1]) if b > 0 else T_MIN, offset=b)
    return getattr(scratch, name)


# ---------------------------------------------------------------------------------------------
# The public pure functions


def accumulated_polarity(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
                         width: int, height: int, t_start: int, t_end: int) -> np.ndarray:
    """Sign of the per-pixel sum of +1 (ON) / -1 (OFF) over ``[t_start, t_end)``: int8 (H, W)."""
    return _one("acc", x, y, t, p, width, height, t_start, t_end)


def sae(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
        width: int, height: int, t_start: int, t_end: int) -> np.ndarray:
    """Surface of active events, ``(t_latest - t_start) / (t_end - t_start)``: float32 (H, W).

    Values lie in [0, 1); pixels without an event are 0.
    """
    return _one("sae", x, y, t, p, width, height, t_start, t_end)


def behi(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
         width: int, height: int, t_start: int, t_end: int) -> np.ndarray:
    """Binary event history image: 1 where any event fell in the window, else 0; uint8 (H, W)."""
    return _one("behi", x, y, t, p, width, height, t_start, t_end)


def tencode(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
            width: int, height: int, t_start: int, t_end: int) -> np.ndarray:
    """Tencode, uint8 (H, W, 3) RGB: ON (0, G, 255), OFF (255, G, 0), empty (0, 0, 0).

    ``G = round_half_up(255 (t_end - t) / (t_end - t_start))`` of the latest event.
    """
    return _one("tencode", x, y, t, p, width, height, t_start, t_end)


def voxel_grid(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
               width: int, height: int, t_start: int, t_end: int, bins: int = 5,
               threads: int = 1) -> np.ndarray:
    """E2VID/E2Depth voxel grid of the window's events: float32 (bins, H, W), not normalized.

    ``threads > 1`` fills the bin planes on that many threads (windows of at least
    ``PARALLEL_MIN_EVENTS`` events): each plane is still summed in E2VID's order by one
    thread, so the grid is bit-identical to the single-threaded one.
    """
    if threads < 1:
        raise ConfigError(f"threads={threads!r} must be at least 1")
    if threads == 1 or bins < 2:
        return _one("voxel", x, y, t, p, width, height, t_start, t_end, bins)
    check_window(t_start, t_end)
    xs, ys, ts, ps = canonical_dtypes(x, y, t, p, width, height)
    w = window_slice(ts, t_start, t_end)
    if w.stop - w.start < PARALLEL_MIN_EVENTS:
        return _one("voxel", xs, ys, ts, ps, width, height, t_start, t_end, bins)
    _check_parallel(xs, ys, ts, ps, width, height, threads)
    return _voxel_parallel(xs[w], ys[w], ts[w], ps[w], width, height, bins, threads)


# Below this many events a window is not worth handing to threads.
PARALLEL_MIN_EVENTS = 1 << 20
_POOL: dict[int, object] = {}


def _pool(threads: int):
    from concurrent.futures import ThreadPoolExecutor

    if threads not in _POOL:
        _POOL[threads] = ThreadPoolExecutor(threads, thread_name_prefix="mmid-voxel")
    return _POOL[threads]


def _check_parallel(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray, width: int,
                    height: int, threads: int) -> None:
    """``check_events`` on ``threads`` slices at once (the kernel releases the GIL)."""
    n = t.size
    cuts = [n * k // threads for k in range(threads + 1)]
    jobs = [_pool(threads).submit(_check_kernel, x[a:b], y[a:b], t[a:b], p[a:b], width, height,
                                  int(t[a - 1]) if a > 0 else T_MIN)
            for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    if any(job.result()[0] != 0 for job in jobs):
        check_events(x, y, t, p, width, height)  # names the first bad event


def _voxel_parallel(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray, width: int,
                    height: int, bins: int, threads: int) -> np.ndarray:
    """The voxel grid of one window's checked events, its planes shared among threads.

    Plane b takes the left shares of run b and the right shares of run b - 1; planes go to
    the least loaded thread, largest first, so the threads finish close together.
    """
    vox = np.zeros((bins, height, width), dtype=np.float32)
    starts, t0, scale, denom = _voxel_runs(t, bins)
    runs = np.diff(starts.astype(np.int64))
    work = runs + np.concatenate([[0], runs[:-1]])
    loads = [0] * threads
    planes: list[list[int]] = [[] for _ in range(threads)]
    for b in sorted(range(bins), key=lambda b: (-int(work[b]), b)):
        k = loads.index(min(loads))
        planes[k].append(b)
        loads[k] += int(work[b])
    jobs = [_pool(threads).submit(_vox_planes, x, y, t, p, vox, starts,
                                  np.array(sorted(bs), dtype=np.uint64), t0, scale, denom)
            for bs in planes if bs]
    for job in jobs:
        job.result()
    return vox


def normalize_voxel_grid(grid: np.ndarray) -> np.ndarray:
    """E2VID's normalization as a separate step: non-zero entries to mean 0 and std 1.

    Mean and standard deviation are taken over the non-zero entries only, the standard
    deviation with Bessel's correction as ``torch.Tensor.std`` does in E2VID; zeros stay 0.
    Computed in float64 and rounded to float32. With fewer than two non-zero entries, or
    all of them equal, the entries are only centred (E2VID would divide by 0 or NaN).
    Returns a new array.
    """
    out = np.array(grid, dtype=np.float32, copy=True)
    nz = out != 0
    n = int(nz.sum())
    if n == 0:
        return out
    vals = out[nz].astype(np.float64)
    mean = vals.mean()
    std = vals.std(ddof=1) if n > 1 else 0.0
    out[nz] = (vals - mean) / std if std > 0 else vals - mean
    return out
