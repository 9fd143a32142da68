"""The sample files' stored depth: 0.1-mm steps, and the metres a reader gets back."""

import numpy as np
import pytest

from mmid.errors import ReleaseCorrupt, RenderInputError
from mmid.formats.sample_layout import DEPTH_STEP_M, depth_metres, depth_steps, loaded_members


def test_depth_steps_keep_every_value_within_half_a_step():
    rng = np.random.default_rng(3)
    depth = np.concatenate([rng.uniform(0.1, 60.0, 200_000), [0.0, 6.5535, 6.5536, 70.0]])
    depth = depth.astype(np.float32)
    steps = depth_steps(depth)
    assert steps.dtype == np.uint32
    assert steps[-4] == 0  # invalid stays invalid
    assert steps[-1] == 700_000  # past uint16's 6.5535 m
    back = depth_metres(steps)
    assert back.dtype == np.float32
    err = np.abs(back.astype(np.float64) - depth.astype(np.float64))
    # half a step, plus the float32 rounding of the metres either way
    assert err.max() <= DEPTH_STEP_M / 2 + 2 * np.spacing(np.float32(70.0))
    # into a caller's buffer, the same steps
    out = np.empty(depth.shape, np.uint32)
    assert depth_steps(depth, out=out) is out and np.array_equal(out, steps)


def test_depth_metres_is_the_nearest_float32():
    rng = np.random.default_rng(4)
    steps = np.concatenate([rng.integers(0, 2**24, 100_000), np.arange(0, 20_000)])
    steps = steps.astype(np.uint32)
    got = depth_metres(steps).astype(np.float64)
    exact = steps.astype(np.float64) / 10_000
    below = np.nextafter(got.astype(np.float32), np.float32(-np.inf)).astype(np.float64)
    above = np.nextafter(got.astype(np.float32), np.float32(np.inf)).astype(np.float64)
    assert (np.abs(got - exact) <= np.abs(below - exact)).all()
    assert (np.abs(got - exact) <= np.abs(above - exact)).all()


def test_depth_out_of_range_or_of_another_dtype_is_refused():
    for bad in (-0.001, np.nan, np.inf, 2.0**32 * DEPTH_STEP_M):
        with pytest.raises(RenderInputError, match="not metres"):
            depth_steps(np.array([1.0, bad], np.float64))
    with pytest.raises(ReleaseCorrupt, match="not int16"):
        depth_metres(np.zeros(3, np.int16))


def test_a_reader_gets_metres_and_older_float_releases_unchanged():
    old = np.array([[1.25, 0.0]], np.float32)
    assert depth_metres(old) is old
    got = loaded_members({"depth": np.array([[12_500, 0]], np.uint32),
                          "acc": np.zeros((1, 2), np.int8)})
    assert got["depth"].dtype == np.float32 and got["depth"].tolist() == [[1.25, 0.0]]
    assert got["acc"].dtype == np.int8
    assert loaded_members({"acc": got["acc"]}) == {"acc": got["acc"]}
