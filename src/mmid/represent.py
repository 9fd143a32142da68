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
- EROS (:class:`ErosSurface`, :func:`eros`): as in the authors' implementation
  (robotology/event-driven, ``EROS::update``): each event multiplies the ``k x k`` square
  centred on it (clipped at the sensor border, the event's own pixel included) by
  ``d = p ** (1 / k)`` and then sets its own pixel to 255. ``k`` is the side of the square
  (odd; the half-width is ``k // 2``); the dataset paper calls it a "radius" but uses the same
  ``k`` in ``d = p^(1/k)``, as the code does. State is float64 from 0 (the authors' code keeps
  8-bit state; the dataset specifies float64) and the frame is the state rounded half to
  even to uint8. A value that decays to 0.5 or below is set to 0: it rounds to 0 and only decays
  further, so no frame changes (the state differs from a plain float64 loop only there).
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from mmid.errors import BagError, ConfigError

REPRESENTATIONS = ("acc", "sae", "behi", "tencode", "eros", "voxel")

# Bits of the window kernel's ``flags``: which outputs to compute.
_ACC, _SAE, _BEHI, _TENC, _VOX = 1, 2, 4, 8, 16
_SPARSE = 32  # outputs arrive zeroed; write only the pixels events touched
_ZERO_VOX = 64  # dense window: the voxel grid must be zeroed first (it is not known clean)
_T_MIN = np.iinfo(np.int64).min
# How many events ahead the kernels prefetch the pixels they will update. Events scatter over
# the sensor, so nearly every update misses the cache; asking for the line early overlaps the
# misses (measured 1.7x on the voxel grid; any distance from 16 to 64 does about as well).
_AHEAD = 32
# Unsigned loop counters and pixel indices: numba then drops the negative-index fix-up it
# adds to every signed index, a third of the voxel loop's instructions (measured 1.3-1.6x).
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_UAHEAD = np.uint64(_AHEAD)


@intrinsic
def _prefetch(typingctx, arr, index):  # pragma: no cover - compiled
    """Hint that ``arr[index]`` (``index`` a tuple, one entry per axis) will be written soon.

    Only a hint: an address outside the array is never dereferenced, so it cannot fault.
    """
    def codegen(context, builder, signature, args):
        aryty, idxty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        idx = [context.cast(builder, v, idxty[k], types.intp)
               for k, v in enumerate(cgutils.unpack_tuple(builder, args[1]))]
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, idx, wraparound=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
            "llvm.prefetch.p0i8")
        # rw = 1 (write), locality = 3 (keep in all cache levels), cache type = 1 (data)
        builder.call(fn, [builder.bitcast(ptr, i8p), ir.Constant(i32, 1), ir.Constant(i32, 3),
                          ir.Constant(i32, 1)])
        return context.get_dummy_value()
    return types.void(arr, index), codegen


class EventError(BagError):
    """Events that break the contract: outside the sensor, out of time order, bad polarity."""


# ---------------------------------------------------------------------------------------------
# Input checking


def _check_coord(a: np.ndarray, size: int, name: str) -> np.ndarray:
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
    xs, ys, ts, ps = _canonical_dtypes(x, y, t, p, width, height)
    check_events(xs, ys, ts, ps, width, height)
    return xs, ys, ts, ps


def _canonical_dtypes(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray,
                      width: int, height: int) -> tuple[np.ndarray, ...]:
    """``canonical_events`` without the final check of the canonical arrays (the values a
    conversion could lose are checked here)."""
    if not (0 < width <= 65535 and 0 < height <= 65535):
        raise ConfigError(f"sensor size {width}x{height} is not in 1..65535")
    arrays = [np.asarray(a) for a in (x, y, t, p)]
    if any(a.ndim != 1 for a in arrays) or len({a.size for a in arrays}) != 1:
        raise EventError("x, y, t, p must be 1-D arrays of one length, got shapes "
                         + ", ".join(str(a.shape) for a in arrays))
    xs = _check_coord(arrays[0], width, "x")
    ys = _check_coord(arrays[1], height, "y")
    if arrays[2].dtype.kind not in "iu":
        raise EventError(f"t must be integer microseconds, got dtype {arrays[2].dtype}")
    ts = np.ascontiguousarray(arrays[2], dtype=np.int64)
    ps = _check_polarity(arrays[3])
    return xs, ys, ts, ps


@numba.njit(cache=True, nogil=True)
def _check_kernel(x, y, t, p, width, height, t_prev):  # pragma: no cover - compiled
    prev = t_prev
    for i in range(t.size):
        if x[i] >= width:
            return 1, i
        if y[i] >= height:
            return 2, i
        if t[i] < prev:
            return 3, i
        prev = t[i]
        if p[i] > 1:
            return 4, i
    return 0, -1


def check_events(x: np.ndarray, y: np.ndarray, t: np.ndarray, p: np.ndarray, width: int,
                 height: int, t_prev: int = _T_MIN, where: str = "event", offset: int = 0) -> None:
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


def _check_window(t_start: int, t_end: int) -> None:
    if not t_end > t_start:
        raise ConfigError(f"window [{t_start}, {t_end}) is empty: t_end must exceed t_start")


# ---------------------------------------------------------------------------------------------
# The window kernel: every windowed representation from one pass over the window's events


@numba.njit(cache=True, nogil=True, inline="always")
def _tenc_green(age, span, inv_den):  # pragma: no cover - compiled
    """``(510 age + span) // (2 span)`` for 0 <= age <= span, without an integer divide.

    The float estimate is off by at most one (the numerator is exact in float64 below 2**53),
    and the two integer checks make the result exact.
    """
    num = 510 * age + span
    den = 2 * span
    q = np.int64(float(num) * inv_den)
    if q * den > num:
        q -= 1
    elif (q + 1) * den <= num:
        q += 1
    return q


# Events are checked a block at a time, in a loop with no early exit that the compiler
# vectorizes, then filled in from cache: cheaper than a check per event in the fill loop.
_BLOCK = np.uint64(256)


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _block_bad(x, y, t, p, lo, hi, wlim, hlim, prev):  # pragma: no cover - compiled
    """Whether any of the events ``lo:hi`` (lo < hi) is outside the sensor, has a polarity
    above 1 or goes back in time (``prev``: the time of the event before ``lo``)."""
    mx = np.uint16(0)
    my = np.uint16(0)
    mp = np.uint8(0)
    for i in range(lo, hi):
        xi = x[i]
        yi = y[i]
        pi = p[i]
        mx = xi if xi > mx else mx
        my = yi if yi > my else my
        mp = pi if pi > mp else mp
    back = t[lo] < prev
    for i in range(lo + _U1, hi):
        back |= t[i] < t[i - _U1]
    return back or np.uint64(mx) >= wlim or np.uint64(my) >= hlim or mp > 1


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _first_bad(x, y, t, p, lo, hi, wlim, hlim, prev):  # pragma: no cover - compiled
    """The position of the first bad event of ``lo:hi``, or -1."""
    for i in range(lo, hi):
        if x[i] >= wlim or y[i] >= hlim or p[i] > 1 or t[i] < prev:
            return np.int64(i)
        prev = t[i]
    return np.int64(-1)


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, check, keep_last,
          do_acc):  # pragma: no cover - compiled
    """The window kernel's pass without a voxel grid: latest event and polarity sum per pixel.

    Returns -1, or (``check``) the position of the first bad event, before writing for it.
    """
    n = np.uint64(t.size)
    lo = _U0
    while lo < n:
        hi = min(lo + _BLOCK, n)
        if check:
            if _block_bad(x, y, t, p, lo, hi, wlim, hlim, prev):
                return _first_bad(x, y, t, p, lo, hi, wlim, hlim, prev)
            prev = t[hi - _U1]
        for i in range(lo, hi):
            # No prefetch here: this loop is short enough for the core to overlap the misses
            # by itself, and on an idle box a prefetch made it slower (285 -> 232 Mev/s).
            r = y[i]
            c = x[i]
            on = p[i] != 0
            # Time-sorted input: the final write is the latest event (ties: the later).
            if keep_last:
                code_of[r, c] = 2 * (t[i] - t_start) + (1 if on else 0)
            if do_acc:
                count[r, c] += 1 if on else -1
        lo = hi
    return np.int64(-1)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _voxel_runs(t, bins):  # pragma: no cover - compiled
    """E2VID's time scaling of one window's events and each bin's run of them.

    Returns ``(starts, t0, scale, denom)``: ``t* = scale (t - t0) / denom`` is E2VID's
    ``(B - 1)(t - t0) / dT`` (``dT = 1`` when all events share one time), computed as it
    computes it, and ``starts[b]`` the first event with ``t* >= b`` (``starts[bins]`` = all
    events). ``t*`` never decreases along sorted ``t``, so each run is found by bisection;
    ``starts`` is kept non-decreasing for any input, so the runs always cover every event once
    (out-of-order times are caught by the checks the lefts pass makes).
    """
    n = np.uint64(t.size)
    t0 = t[0] if n > 0 else np.int64(0)
    span = t[n - _U1] - t0 if n > 0 else np.int64(0)
    denom = float(span) if span != 0 else 1.0
    scale = float(bins - 1)
    starts = np.empty(bins + 1, dtype=np.uint64)
    starts[0] = _U0
    for b in range(1, bins):
        lo = starts[b - 1]
        hi = n
        fb = float(b)
        while lo < hi:
            mid = lo + (hi - lo) // np.uint64(2)
            if scale * float(t[mid] - t0) / denom >= fb:
                hi = mid
            else:
                lo = mid + _U1
        starts[b] = lo
    starts[bins] = n
    return starts, t0, scale, denom


@numba.njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _vox_lefts(x, y, t, p, t_start, vox, code_of, count, b, lo, hi, t0, scale, denom, wlim,
               hlim, prev, check, keep_last, do_acc):  # pragma: no cover - compiled
    """Left shares of the events ``lo:hi`` (run ``b``) into bin ``b``, checking each event
    first with ``check``, and the latest event / polarity sum per pixel where asked."""
    fb = float(b)
    last = hi - _U1
    b0 = lo
    while b0 < hi:
        b1 = min(b0 + _BLOCK, hi)
        if check:
            if _block_bad(x, y, t, p, b0, b1, wlim, hlim, prev):
                return _first_bad(x, y, t, p, b0, b1, wlim, hlim, prev)
            prev = t[b1 - _U1]
        for i in range(b0, b1):
            ia = min(i + _UAHEAD, last)
            _prefetch(vox, (b, y[ia], x[ia]))
            if keep_last:
                _prefetch(code_of, (y[ia], x[ia]))
            elif do_acc:
                _prefetch(count, (y[ia], x[ia]))
            r = y[i]
            c = x[i]
            on = p[i] != 0
            ts = scale * float(t[i] - t0) / denom
            w = 1.0 - (ts - fb)
            vox[b, r, c] += w if on else -w
            if keep_last:
                code_of[r, c] = 2 * (t[i] - t_start) + (1 if on else 0)
            if do_acc:
                count[r, c] += 1 if on else -1
        b0 = b1
    return np.int64(-1)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _vox_rights(x, y, t, p, vox, b, lo, hi, t0, scale, denom):  # pragma: no cover - compiled
    """Right shares of the events ``lo:hi`` (run ``b - 1``, already checked) into bin ``b``."""
    fb1 = float(b) - 1.0
    last = hi - _U1
    for j in range(lo, hi):
        ja = min(j + _UAHEAD, last)
        _prefetch(vox, (b, y[ja], x[ja]))
        ts = scale * float(t[j] - t0) / denom
        w = ts - fb1
        vox[b, y[j], x[j]] += w if p[j] != 0 else -w


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _window_kernel(x, y, t, p, t_start, t_end, flags, code_of, count,
                   acc, sae, behi, tenc, vox, sensor_w, sensor_h, check,
                   t_prev):  # pragma: no cover - compiled
    """Fill the requested outputs from the events of one window (already cut to it).

    With ``check``, every event is checked as it is read (inside the ``sensor_w x sensor_h``
    sensor, polarity 0/1, times non-decreasing from ``t_prev``) before anything is written
    for it: that costs a few compares, where a separate checking pass costs a second read of
    every event from memory. Returns -1, or the position of the first bad event found, in
    which case the scratch and outputs are left part-filled (the caller resets them).

    Per-pixel scratch, left as found: ``code_of`` the latest event as ``2 (t - t_start) + on``
    (-1: none), ``count`` the polarity sum. When both are needed they are interleaved views of
    one buffer, so an event costs one scattered access for both; the output passes read the
    latest event from ``code_of`` instead of gathering it from ``t`` and ``p``. With ``_SPARSE`` the outputs
    arrive all zero and only touched pixels are written; without it every pixel is written
    (and the voxel grid zeroed first under ``_ZERO_VOX``). The per-pixel code is written out
    twice on purpose: a call per pixel costs array refcounting.
    """
    n = t.size
    un = np.uint64(n)
    wlim = np.uint64(sensor_w)
    hlim = np.uint64(sensor_h)
    prev = t_prev
    height = max(code_of.shape[0], count.shape[0])
    width = max(code_of.shape[1], count.shape[1])
    do_acc = (flags & _ACC) != 0
    sparse = (flags & _SPARSE) != 0
    need_last = (flags & (_SAE | _BEHI | _TENC)) != 0
    # The sparse output pass finds touched pixels through the latest-event record.
    keep_last = need_last or (sparse and do_acc)
    if (flags & _VOX) == 0:
        # Spelled out per case so that each loop carries only the work it needs: with the
        # flags tested inside one loop, LLVM keeps them there (acc alone ran 1.5x slower).
        if check:
            if keep_last and do_acc:
                bad = _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, True, True, True)
            elif keep_last:
                bad = _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, True, True, False)
            elif do_acc:
                bad = _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, True, False, True)
            else:  # nothing to fill (EROS only): still check
                bad = _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, True, False,
                            False)
            if bad >= 0:
                return bad
        elif keep_last and do_acc:
            _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, False, True, True)
        elif keep_last:
            _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, False, True, False)
        elif do_acc:
            _scan(x, y, t, p, t_start, code_of, count, wlim, hlim, prev, False, False, True)
    else:
        bins = vox.shape[0]
        if (flags & _ZERO_VOX) != 0 and not sparse:
            vox[:] = 0.0
        # E2VID adds every left share before any right share, and float32 sums depend on
        # order. Bin b gets left shares only from the events with floor(t*) = b and right
        # shares only from those with floor(t*) = b - 1; in sorted input both are contiguous
        # runs, so bin by bin "lefts of run b, then rights of run b - 1" is E2VID's order
        # while touching one bin plane at a time. The lefts walk every event once, in order,
        # so the checks and the per-pixel updates of the other representations ride along.
        starts, t0, scale, denom = _voxel_runs(t, bins)
        alone = not (keep_last or do_acc)
        for b in range(np.uint64(bins)):
            lo = starts[b]
            hi = starts[b + 1]
            p0 = t[lo - _U1] if lo > 0 else t_prev
            # Literal flags: each loop carries only its own work (voxel alone: 1.05-1.1x).
            if check and alone:
                bad = _vox_lefts(x, y, t, p, t_start, vox, code_of, count, b, lo, hi, t0, scale,
                                 denom, wlim, hlim, p0, True, False, False)
            elif check:
                bad = _vox_lefts(x, y, t, p, t_start, vox, code_of, count, b, lo, hi, t0, scale,
                                 denom, wlim, hlim, p0, True, keep_last, do_acc)
            elif alone:
                bad = _vox_lefts(x, y, t, p, t_start, vox, code_of, count, b, lo, hi, t0, scale,
                                 denom, wlim, hlim, p0, False, False, False)
            else:
                bad = _vox_lefts(x, y, t, p, t_start, vox, code_of, count, b, lo, hi, t0, scale,
                                 denom, wlim, hlim, p0, False, keep_last, do_acc)
            if bad >= 0:
                return bad
            if b > 0:
                _vox_rights(x, y, t, p, vox, b, starts[b - _U1], lo, t0, scale, denom)
    if not (do_acc or need_last):
        return np.int64(-1)
    span_w = t_end - t_start
    fspan = float(span_w)
    inv_den = 1.0 / float(2 * span_w)
    if sparse:
        # Outputs arrive zeroed: visit each touched pixel once (its record is then cleared).
        for i in range(un):
            ia = min(i + _UAHEAD, un - _U1)
            _prefetch(code_of, (y[ia], x[ia]))
            r = y[i]
            c = x[i]
            code = code_of[r, c]
            if code < 0:
                continue
            age = code >> 1
            if do_acc:
                s = count[r, c]
                acc[r, c] = 1 if s > 0 else (-1 if s < 0 else 0)
                count[r, c] = 0
            if (flags & _SAE) != 0:
                sae[r, c] = float(age) / fspan
            if (flags & _BEHI) != 0:
                behi[r, c] = 1
            if (flags & _TENC) != 0:
                tenc[r, c, 1] = _tenc_green(span_w - age, span_w, inv_den)
                if (code & 1) != 0:
                    tenc[r, c, 0] = 0
                    tenc[r, c, 2] = 255
                else:
                    tenc[r, c, 0] = 255
                    tenc[r, c, 2] = 0
            code_of[r, c] = -1
        return np.int64(-1)
    for r in range(np.uint64(height)):
        for c in range(np.uint64(width)):
            if do_acc:
                s = count[r, c]
                acc[r, c] = 1 if s > 0 else (-1 if s < 0 else 0)
                count[r, c] = 0
            if not need_last:
                continue
            code = code_of[r, c]
            if code >= 0:
                age = code >> 1
                if (flags & _SAE) != 0:
                    sae[r, c] = float(age) / fspan
                if (flags & _BEHI) != 0:
                    behi[r, c] = 1
                if (flags & _TENC) != 0:
                    tenc[r, c, 1] = _tenc_green(span_w - age, span_w, inv_den)
                    if (code & 1) != 0:
                        tenc[r, c, 0] = 0
                        tenc[r, c, 2] = 255
                    else:
                        tenc[r, c, 0] = 255
                        tenc[r, c, 2] = 0
                code_of[r, c] = -1
                continue
            if (flags & _SAE) != 0:
                sae[r, c] = 0.0
            if (flags & _BEHI) != 0:
                behi[r, c] = 0
            if (flags & _TENC) != 0:
                tenc[r, c, 0] = 0
                tenc[r, c, 1] = 0
                tenc[r, c, 2] = 0
    return np.int64(-1)


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _clear_kernel(x, y, flags, acc, sae, behi, tenc, vox):  # pragma: no cover - compiled
    """Zero the output pixels these events touched (all voxel bins included)."""
    for i in range(np.uint64(x.size)):
        r = y[i]
        c = x[i]
        if (flags & _ACC) != 0:
            acc[r, c] = 0
        if (flags & _SAE) != 0:
            sae[r, c] = 0.0
        if (flags & _BEHI) != 0:
            behi[r, c] = 0
        if (flags & _TENC) != 0:
            tenc[r, c, 0] = 0
            tenc[r, c, 1] = 0
            tenc[r, c, 2] = 0
        if (flags & _VOX) != 0:
            for b in range(np.uint64(vox.shape[0])):
                vox[b, r, c] = 0.0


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
               t_prev: int = _T_MIN) -> None:
        """Fill the buffers from canonical events of exactly one window.

        ``checked=False``: the events are checked while they are read (``t_prev``: the time of
        the event before them) and the first bad one raises :class:`EventError`, the buffers
        then reset to their state between windows.
        """
        if t.size >= 2**31:
            raise ConfigError(f"{t.size} events in one window: at most 2**31 - 1 per call")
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


def window_slice(t: np.ndarray, t_start: int, t_end: int) -> slice:
    """The positions of sorted ``t`` inside the half-open window ``[t_start, t_end)``."""
    a = int(np.searchsorted(t, t_start, side="left"))
    b = int(np.searchsorted(t, t_end, side="left"))
    return slice(a, max(a, b))


def _one(name: str, x, y, t, p, width, height, t_start, t_end, bins=5) -> np.ndarray:
    _check_window(t_start, t_end)
    xs, ys, ts, ps = _canonical_dtypes(x, y, t, p, width, height)
    w = window_slice(ts, t_start, t_end)
    # The window's events are checked by the kernel as it reads them; the rest here, in
    # order, so the first bad event of the arrays is the one named.
    a, b = w.start, w.stop
    check_events(xs[:a], ys[:a], ts[:a], ps[:a], width, height)
    scratch = WindowScratch(width, height, (name,), bins)
    try:
        scratch.render(xs[w], ys[w], ts[w], ps[w], t_start, t_end, checked=False,
                       t_prev=int(ts[a - 1]) if a > 0 else _T_MIN)
    except EventError:
        check_events(xs, ys, ts, ps, width, height)  # names the event by its global position
        raise
    check_events(xs[b:], ys[b:], ts[b:], ps[b:], width, height,
                 t_prev=int(ts[b - 1]) if b > 0 else _T_MIN, offset=b)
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
    _check_window(t_start, t_end)
    xs, ys, ts, ps = _canonical_dtypes(x, y, t, p, width, height)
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
                                  int(t[a - 1]) if a > 0 else _T_MIN)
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


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _vox_planes(x, y, t, p, vox, starts, planes, t0, scale, denom):  # pragma: no cover
    """Fill the voxel-grid planes ``planes`` (each alone, in E2VID's order)."""
    for k in range(planes.size):
        b = planes[k]
        lo = starts[b]
        hi = starts[b + _U1]
        _vox_lefts(x, y, t, p, np.int64(0), vox, vox[0], vox[0], b, lo, hi, t0, scale, denom,
                   _U0, _U0, np.int64(0), False, False, False)
        if b > 0:
            _vox_rights(x, y, t, p, vox, b, starts[b - _U1], lo, t0, scale, denom)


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


# ---------------------------------------------------------------------------------------------
# EROS
#
# The surface is kept as a per-pixel count n of decays since the pixel was last set to 255:
# its float64 value is table[n], where table[0] = 255 and table[n] = table[n - 1] * d is the
# very product a float64 surface would hold after n multiplications, so values are bitwise
# those of a float64 surface. A count is small (one byte at the defaults), which keeps the
# whole surface in cache; that is where EROS's speed comes from.

_EROS_MAX_STEPS = 1 << 24


def eros_decay(k: int, p: float) -> float:
    """``d = p ** (1 / k)``, after checking ``k`` (odd, >= 1) and ``p`` (0 < p < 1)."""
    if not (isinstance(k, int | np.integer) and k >= 1 and k % 2 == 1):
        raise ConfigError(f"EROS k={k!r} must be an odd integer >= 1 (the side of the square; "
                          "the authors' code silently uses k+1 for even k)")
    if not 0.0 < float(p) < 1.0:
        raise ConfigError(f"EROS p={p!r} must lie strictly between 0 and 1")
    return float(p) ** (1.0 / int(k))


def eros_table(decay: float) -> np.ndarray:
    """Surface values after n decays: 255, 255 d, (255 d) d, ... down to the first value that
    is <= 0.5, which is replaced by 0 (the last entry)."""
    values = [255.0]
    while values[-1] > 0.5:
        if len(values) > _EROS_MAX_STEPS:
            raise ConfigError(f"EROS decay {decay!r} is too close to 1: more than "
                              f"{_EROS_MAX_STEPS} events to fade a pixel")
        values.append(values[-1] * decay)
    values[-1] = 0.0
    return np.array(values, dtype=np.float64)


_ONES8 = np.uint64(0x0101010101010101)
_HIGH8 = np.uint64(0x8080808080808080)
_ONES7 = np.uint64(0x0001010101010101)


@intrinsic
def _load_u64(typingctx, arr, offset):  # pragma: no cover - compiled
    """The 8 bytes at byte ``offset`` of ``arr``'s data as one (unaligned) little-endian word."""
    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        ptr = builder.gep(builder.bitcast(ary.data, ir.IntType(8).as_pointer()), [idx])
        return builder.load(builder.bitcast(ptr, ir.IntType(64).as_pointer()), align=1)
    return types.uint64(arr, offset), codegen


@intrinsic
def _store_u64(typingctx, arr, offset, value):  # pragma: no cover - compiled
    """Write a word to the 8 bytes at byte ``offset`` of ``arr``'s data (unaligned)."""
    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        ptr = builder.gep(builder.bitcast(ary.data, ir.IntType(8).as_pointer()), [idx])
        builder.store(args[2], builder.bitcast(ptr, ir.IntType(64).as_pointer()), align=1)
        return context.get_dummy_value()
    return types.void(arr, offset, value), codegen


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _eros_kernel(buf, x, y, half, nmax, width, swar):  # pragma: no cover - compiled
    """Apply events to the decay counts ``buf`` (C-contiguous; rows padded by >= 8 bytes).

    With ``swar`` (one-byte counts, nmax <= 127, k = 7) a square row of 7 counts is updated
    as one unaligned 64-bit word starting at the square's first column: per byte, +1 where
    the count is below nmax, the eighth byte left as it is. Bytes stay below 128, so adding
    ``0x80 - nmax`` sets a byte's high bit exactly when it has reached nmax, and no carry
    crosses bytes. The eighth byte is at most column ``width``, inside the row's padding.
    Arrays are indexed in 2-D throughout: taking row views costs a reference count each.
    """
    height = buf.shape[0]
    row = np.int64(buf.shape[1])
    one = buf.dtype.type(1)
    k_add = np.uint64(0x80 - np.int64(nmax)) * _ONES8
    u7 = np.uint64(7)
    for i in range(x.size):
        xi = np.int64(x[i])
        yi = np.int64(y[i])
        interior = 3 <= yi < height - 3 and 3 <= xi < width - 3
        if swar and half == 3 and interior:
            off = (yi - 3) * row + (xi - 3)
            for _ in range(7):
                w = _load_u64(buf, off)
                _store_u64(buf, off, w + (((~((w + k_add) & _HIGH8) & _HIGH8) >> u7) & _ONES7))
                off += row
        elif half == 3 and interior:
            for dr in range(7):
                r = yi - 3 + dr
                for dc in range(7):
                    c = xi - 3 + dc
                    v = buf[r, c]
                    buf[r, c] = v + one * (v < nmax)
        else:
            for r in range(max(yi - half, 0), min(yi + half + 1, height)):
                for c in range(max(xi - half, 0), min(xi + half + 1, width)):
                    v = buf[r, c]
                    buf[r, c] = v + one * (v < nmax)
        buf[yi, xi] = 0


@numba.njit(cache=True, nogil=True)
def _eros_frame_kernel(steps, lut, out):  # pragma: no cover - compiled
    height, width = steps.shape
    for r in range(height):
        for c in range(width):
            out[r, c] = lut[steps[r, c]]


class ErosSurface:
    """The EROS surface of one sensor, kept across windows for a whole recording.

    ``update(x, y)`` applies events in the order given; ``frame()`` is the surface now, uint8;
    ``state`` is the float64 surface. Values that decay to 0.5 or below are set to 0: they
    round to 0 and only decay further, so no frame changes.
    """

    def __init__(self, width: int, height: int, k: int = 7, p: float = 0.3) -> None:
        if not (0 < width <= 65535 and 0 < height <= 65535):
            raise ConfigError(f"sensor size {width}x{height} is not in 1..65535")
        self.width, self.height, self.k, self.p = width, height, int(k), float(p)
        self.decay = eros_decay(k, p)
        self.table = eros_table(self.decay)
        self.nmax = self.table.size - 1
        self.lut = np.rint(self.table).astype(np.uint8)  # rint: half to even, as cvRound
        dtype = np.uint8 if self.nmax <= 0xFF else np.uint16 if self.nmax <= 0xFFFF else np.uint32
        # Rows padded by 8 bytes or more, so one-byte counts can be updated 8 at a time.
        self._buf = np.full((height, -(-width // 8) * 8 + 8), self.nmax, dtype=dtype)
        self._swar = dtype == np.uint8 and self.nmax <= 127
        self.steps = self._buf[:, :width]  # decay count per pixel; nmax means 0

    @property
    def state(self) -> np.ndarray:
        """The float64 surface (a new array)."""
        return self.table[self.steps]

    @state.setter
    def state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=np.float64)
        if value.shape != (self.height, self.width):
            raise ConfigError(f"EROS state has shape {value.shape}, expected "
                              f"{(self.height, self.width)}")
        # The table decreases; look each value up and insist on an exact match.
        rev = self.table[::-1]
        flat = value.ravel()
        pos = np.clip(np.searchsorted(rev, flat), 0, rev.size - 1)
        bad = np.flatnonzero(rev[pos] != flat)
        if bad.size:
            r, c = divmod(int(bad[0]), self.width)
            raise ConfigError(f"EROS state at (x={c}, y={r}) = {value[r, c]!r} is not a value "
                              f"an EROS surface with k={self.k}, p={self.p} can hold")
        self.steps[...] = (self.table.size - 1 - pos).reshape(value.shape)

    def update(self, x: np.ndarray, y: np.ndarray) -> None:
        """Apply events at (x, y), in order. Out-of-sensor coordinates raise EventError."""
        xs = _check_coord(x, self.width, "x")
        ys = _check_coord(y, self.height, "y")
        if xs.ndim != 1 or xs.shape != ys.shape:
            raise EventError(f"x and y must be 1-D arrays of one length, got {xs.shape}, "
                             f"{ys.shape}")
        bad = np.flatnonzero((xs >= self.width) | (ys >= self.height))
        if bad.size:
            i = int(bad[0])
            raise EventError(f"event {i}: ({int(xs[i])}, {int(ys[i])}) is outside the "
                             f"{self.width}x{self.height} sensor")
        self.update_checked(xs, ys)

    def update_checked(self, x: np.ndarray, y: np.ndarray) -> None:
        """``update`` for uint16 arrays already known to lie inside the sensor."""
        _eros_kernel(self._buf, x, y, self.k // 2, self._buf.dtype.type(self.nmax),
                     self.width, self._swar)

    def frame(self, out: np.ndarray | None = None) -> np.ndarray:
        """The surface rounded half to even to uint8 (H, W)."""
        if out is None:
            out = np.empty((self.height, self.width), dtype=np.uint8)
        _eros_frame_kernel(self.steps, self.lut, out)
        return out


def eros(x: np.ndarray, y: np.ndarray, width: int, height: int, k: int = 7, p: float = 0.3,
         state: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Functional EROS: apply the events to ``state`` (zeros if None, never modified).

    Returns ``(frame, new_state)``: the uint8 surface and the float64 state after the events,
    so consecutive calls chain exactly like one :class:`ErosSurface`.
    """
    surface = ErosSurface(width, height, k, p)
    if state is not None:
        surface.state = state
    surface.update(x, y)
    return surface.frame(), surface.state
