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


def test_npy_rows_refuse_a_truncated_or_foreign_file_with_the_readers_error(tmp_path):
    from mmid.errors import IntermediateCorrupt, ReleaseCorrupt

    path = tmp_path / "cut.npy"
    np.save(path, np.arange(24, dtype=np.int16).reshape(4, 6))
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size - 3)
    with pytest.raises(IntermediateCorrupt, match=r"cut\.npy: not a readable \.npy stack: "
                       r"173 bytes, its header \(int16\[4, 6\]\) needs 176"):
        NpyRows(path)
    with pytest.raises(ReleaseCorrupt, match=r"cut\.npy"):
        NpyRows(path, ReleaseCorrupt)
    junk = tmp_path / "junk.npy"
    junk.write_bytes(b"PK\x03\x04 not an array")
    with pytest.raises(IntermediateCorrupt, match=r"junk\.npy: not a readable \.npy stack"):
        NpyRows(junk)


def test_npy_rows_name_a_file_cut_while_open(tmp_path):
    path = tmp_path / "cut.npy"
    # rows larger than the reader's buffer, so the cut is not read ahead at open
    frames = np.arange(4 * 65536, dtype=np.int16).reshape(4, 65536)
    np.save(path, frames)
    rows = NpyRows(path)
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size - 3)
    np.testing.assert_array_equal(rows.row(2), frames[2])
    with pytest.raises(MmidError, match=r"cut\.npy: truncated at sample 3"):
        rows.row(3)
    rows.close()
