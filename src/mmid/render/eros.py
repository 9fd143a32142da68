"""EROS: the event surface kept across windows for a whole recording (its convention is in
``mmid.render.representations``).

The surface is kept as a per-pixel count n of decays since the pixel was last set to 255:
its float64 value is table[n], where table[0] = 255 and table[n] = table[n - 1] * d is the
very product a float64 surface would hold after n multiplications, so values are bitwise
those of a float64 surface. A count is small (one byte at the defaults), which keeps the
whole surface in cache; that is where EROS's speed comes from.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from mmid.errors import ConfigError, RenderInputError
from mmid.render.events import EventError, check_coord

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
            raise RenderInputError(f"sensor size {width}x{height} is not in 1..65535")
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
            raise RenderInputError(f"EROS state has shape {value.shape}, expected "
                                   f"{(self.height, self.width)}")
        # The table decreases; look each value up and insist on an exact match.
        rev = self.table[::-1]
        flat = value.ravel()
        pos = np.clip(np.searchsorted(rev, flat), 0, rev.size - 1)
        bad = np.flatnonzero(rev[pos] != flat)
        if bad.size:
            r, c = divmod(int(bad[0]), self.width)
            raise RenderInputError(f"EROS state at (x={c}, y={r}) = {value[r, c]!r} is not "
                                   f"a value an EROS surface with k={self.k}, p={self.p} can hold")
        self.steps[...] = (self.table.size - 1 - pos).reshape(value.shape)

    def update(self, x: np.ndarray, y: np.ndarray) -> None:
        """Apply events at (x, y), in order. Out-of-sensor coordinates raise EventError."""
        xs = check_coord(x, self.width, "x")
        ys = check_coord(y, self.height, "y")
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
