"""mmid.formats.npy: NpyOut writes what numpy reads; NpyRows reads it back."""

from __future__ import annotations

import numpy as np
import pytest

from mmid.errors import MmidError
from mmid.formats.npy import NpyOut, NpyRows


def test_npy_out_and_rows_round_trip_into_a_reused_buffer(tmp_path):
    frames = np.random.default_rng(1).random((4, 3, 5, 2), dtype=np.float32)
    path = tmp_path / "stack.npy"
    out = NpyOut(path, np.float32, frames.shape)
    for i in (2, 0, 3, 1):  # any order: each frame lands at its own offset
        out.write(i, frames[i])
    out.close()
    np.testing.assert_array_equal(np.load(path), frames)
    rows = NpyRows(path)
    buf = np.empty(frames.shape[1:], np.float32)
    for i in range(4):
        got = rows.row(i, buf)
        assert got is buf
        np.testing.assert_array_equal(got, frames[i])
    np.testing.assert_array_equal(rows.row(1), frames[1])  # a fresh array without a buffer
    with pytest.raises(ValueError, match="does not hold a row"):
        rows.row(0, np.empty(frames.shape[1:], np.float64))
    rows.close()


def test_npy_rows_names_a_truncated_file(tmp_path):
    path = tmp_path / "cut.npy"
    np.save(path, np.arange(24, dtype=np.int16).reshape(4, 6))
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size - 3)
    rows = NpyRows(path)
    np.testing.assert_array_equal(rows.row(2), np.arange(12, 18))
    with pytest.raises(MmidError, match=r"cut\.npy: truncated at sample 3"):
        rows.row(3)
    rows.close()
