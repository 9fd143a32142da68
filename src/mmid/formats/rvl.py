"""The RVL depth codec's decoding kernel (compressed_depth_image_transport's ``rvl``), compiled
with numba: kept apart from ``mmid.formats.images`` so that reading frames needs numba only
where a recording carries RVL depth."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, inline="always")
def _rvl_varint(words, wi, word, left):  # pragma: no cover
    """One RVL number: 3-bit nibbles, high bit set while more follow, from 32-bit words read
    high nibble first. Returns (value, wi, word, left, ok); ok False: out of words."""
    value = np.int64(0)
    shift = 0
    while True:
        if left == 0:
            if wi >= words.shape[0]:
                return value, wi, word, left, False
            word = words[wi]
            wi += 1
            left = 8
        nib = (word >> np.uint32(28)) & np.uint32(0xF)
        value |= np.int64(nib & np.uint32(7)) << shift
        shift += 3
        word = np.uint32((np.uint64(word) << np.uint64(4)) & np.uint64(0xFFFFFFFF))
        left -= 1
        if (nib & np.uint32(8)) == 0:
            return value, wi, word, left, True


@numba.njit(cache=True, nogil=True)
def rvl_kernel(words, out):  # pragma: no cover
    """RvlCodec::DecompressRVL: 0 done, 1 out of words, 2 a run past the end."""
    n = out.shape[0]
    wi = 0
    word = np.uint32(0)
    left = 0
    pos = 0
    prev = np.int64(0)
    while pos < n:
        for kind in range(2):  # a run of zeros, then a run of non-zero pixels
            value, wi, word, left, ok = _rvl_varint(words, wi, word, left)
            if not ok:
                return 1
            if pos + value > n:
                return 2
            if kind == 0:
                pos += value  # out is zero already
            else:
                for _ in range(value):
                    p, wi, word, left, ok = _rvl_varint(words, wi, word, left)
                    if not ok:
                        return 1
                    delta = (p >> 1) ^ -(p & 1)
                    prev = (prev + delta) & 0xFFFF
                    out[pos] = prev
                    pos += 1
            if pos >= n:
                break
    return 0
