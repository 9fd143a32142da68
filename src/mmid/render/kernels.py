"""The compiled code of the windowed representations: ``_window_kernel`` fills every one of
them from one pass over a window's events, the event checks riding along.

Moved unchanged from ``mmid.represent``, names included: BENCHMARKS.md measures this code and
the sample files' bytes depend on it. The leading underscores say it is the package's own
(``events``, ``scratch`` and ``representations`` call it), not the stage's face.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

# Bits of the window kernel's ``flags``: which outputs to compute.
_ACC, _SAE, _BEHI, _TENC, _VOX = 1, 2, 4, 8, 16
_SPARSE = 32  # outputs arrive zeroed; write only the pixels events touched
_ZERO_VOX = 64  # dense window: the voxel grid must be zeroed first (it is not known clean)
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


# ---------------------------------------------------------------------------------------------
# Event checks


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


# ---------------------------------------------------------------------------------------------
# The voxel grid on threads: one call per group of bin planes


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
