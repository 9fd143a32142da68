"""The sample files' stored forms: the depth in 0.1-mm steps, the sparse representations at their
support, and what a reader gets back."""

import numpy as np
import pytest

from mmid.errors import ReleaseCorrupt, RenderInputError
from mmid.formats.sample_layout import (
    DEPTH_STEP_M,
    FRAME_SHAPE,
    SPARSE,
    SUPPORT,
    compact_members,
    depth_metres,
    depth_steps,
    loaded_members,
    stored_members,
)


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
    # the last one would round to 2**32 steps and wrap to 0, "invalid"
    for bad in (-0.001, np.nan, np.inf, -np.inf, (2.0**32 - 0.25) * DEPTH_STEP_M):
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


def _frames(rng, h=6, w=7, bins=3):
    """Sparse frames as render makes them: zero but at a few pixels, a -0.0 among them."""
    hit = rng.random((h, w)) < 0.2
    acc = np.where(hit, rng.integers(-1, 2, (h, w)), 0).astype(np.int8)
    sae = np.where(hit, rng.random((h, w)), 0).astype(np.float32)
    voxel = np.where(hit, rng.normal(size=(bins, h, w)), 0).astype(np.float32)
    ys, xs = np.nonzero(~hit)
    voxel[1, ys[0], xs[0]] = -0.0  # a pixel only a sign bit marks
    tencode = np.where(hit[..., None], rng.integers(0, 256, (h, w, 3)), 0).astype(np.uint8)
    return {"depth": np.ones((h, w), np.uint32), "acc": acc, "sae": sae,
            "behi": hit.astype(np.uint8), "tencode": tencode, "eros": rng.integers(
                0, 256, (h, w)).astype(np.uint8), "voxel": voxel}


def test_sparse_members_come_back_bit_for_bit():
    rng = np.random.default_rng(5)
    frames = _frames(rng)
    stored = compact_members(frames, list(SPARSE))
    assert list(stored) == ["depth", SUPPORT, FRAME_SHAPE, "acc", "sae", "behi", "tencode",
                            "eros", "voxel"]
    n = stored[SUPPORT].size
    assert stored[FRAME_SHAPE].tolist() == [6, 7] and 0 < n < 42
    assert stored["voxel"].shape == (3, n) and stored["tencode"].shape == (n, 3)
    assert stored["eros"].shape == (6, 7)  # not sparse: stored whole
    back = loaded_members(stored)
    assert list(back) == ["depth", "acc", "sae", "behi", "tencode", "eros", "voxel"]
    for name in SPARSE:
        assert back[name].dtype == frames[name].dtype
        assert back[name].tobytes() == frames[name].tobytes(), name  # -0.0 included
    # only what is asked for, with the support read alongside
    files = list(stored)
    assert stored_members(files, ["sae"]) == ["sae", SUPPORT, FRAME_SHAPE]
    assert stored_members(files, ["eros"]) == ["eros"]
    got = loaded_members({m: stored[m] for m in stored_members(files, ["sae"])}, ["sae"])
    assert list(got) == ["sae"] and got["sae"].tobytes() == frames["sae"].tobytes()
    # nothing sparse asked: the file as it is
    assert compact_members(frames, []) is frames


def test_a_damaged_support_is_named():
    rng = np.random.default_rng(6)
    stored = compact_members(_frames(rng), list(SPARSE))
    sup = stored[SUPPORT]
    for bad in (sup + 1000, sup[::-1].copy(), sup.astype(np.float64), sup.astype(np.int64)):
        with pytest.raises(ReleaseCorrupt, match="support"):
            loaded_members({**stored, SUPPORT: bad})
    with pytest.raises(ReleaseCorrupt, match="values for"):
        loaded_members({**stored, "acc": stored["acc"][:-1]})
    with pytest.raises(ReleaseCorrupt, match="values for"):
        loaded_members({**stored, "voxel": stored["voxel"][0]})  # a voxel grid without bins
    with pytest.raises(ReleaseCorrupt, match="not a frame's"):
        loaded_members({**stored, FRAME_SHAPE: np.array([-6, 7])})
    for gone in (FRAME_SHAPE, SUPPORT):
        with pytest.raises(ReleaseCorrupt, match="come together"):
            loaded_members({k: v for k, v in stored.items() if k != gone})
    # asking for the support alone brings the frame's shape with it
    assert stored_members(list(stored), [SUPPORT]) == [SUPPORT, FRAME_SHAPE]
    got = loaded_members({m: stored[m] for m in (SUPPORT, FRAME_SHAPE)}, [SUPPORT])
    assert np.array_equal(got[SUPPORT], sup)
