"""A frame stack cut to the frames kept is byte for byte what numpy writes for those frames:
the release's checksums must not depend on how many rows ingest laid out."""

from __future__ import annotations

import io

import numpy as np
import pytest

from mmid.ingest.store import shrink_npy


@pytest.mark.parametrize(("laid_out", "kept"), [(40, 38), (1000, 999), (100000, 9), (5, 5),
                                                (3, 0)])
def test_a_shrunk_stack_is_what_numpy_saves(tmp_path, laid_out, kept):
    a = np.arange(laid_out * 6, dtype=np.uint16).reshape(laid_out, 2, 3)
    np.save(tmp_path / "a.npy", a)
    shrink_npy(tmp_path / "a.npy", kept)
    want = io.BytesIO()
    np.save(want, a[:kept])
    assert (tmp_path / "a.npy").read_bytes() == want.getvalue()
