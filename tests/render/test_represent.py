"""Every representation against a slow reference loop written from its definition."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmid import render as R
from mmid.errors import ConfigError, RenderInputError
from mmid.render import representations

CONVENTIONS = ("u8", "pm1", "bool", "i64")


def as_convention(on: np.ndarray, conv: str) -> np.ndarray:
    """ON/OFF flags written in one of the accepted polarity conventions."""
    if conv == "u8":
        return on.astype(np.uint8)
    if conv == "pm1":
        return np.where(on, 1, -1).astype(np.int8)
    if conv == "bool":
        return on.astype(bool)
    return on.astype(np.int64)


@st.composite
def event_sets(draw, max_n=40):
    """Small sensors (so most events sit on a border), few distinct times (so ties happen)."""
    width = draw(st.integers(1, 6))
    height = draw(st.integers(1, 5))
    n = draw(st.integers(0, max_n))
    t = np.sort(np.array(draw(st.lists(st.integers(0, 25), min_size=n, max_size=n)),
                         dtype=np.int64))
    x = np.array(draw(st.lists(st.integers(0, width - 1), min_size=n, max_size=n)),
                 dtype=np.uint16)
    y = np.array(draw(st.lists(st.integers(0, height - 1), min_size=n, max_size=n)),
                 dtype=np.uint16)
    on = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    conv = draw(st.sampled_from(CONVENTIONS))
    t_start = draw(st.integers(-3, 20))
    t_end = draw(st.integers(t_start + 1, 30))
    return x, y, t, as_convention(on, conv), on, width, height, t_start, t_end


def reference(x, y, t, on, width, height, t_start, t_end):
    """acc, sae, behi, tencode straight from the definitions, one event at a time."""
    total = np.zeros((height, width), dtype=np.int64)
    latest: dict[tuple[int, int], int] = {}
    for i in range(t.size):
        if not t_start <= t[i] < t_end:
            continue
        key = (int(y[i]), int(x[i]))
        total[key] += 1 if on[i] else -1
        if key not in latest or t[i] >= t[latest[key]]:  # ties: the later event wins
            latest[key] = i
    acc = np.sign(total).astype(np.int8)
    sae = np.zeros((height, width), dtype=np.float32)
    behi = np.zeros((height, width), dtype=np.uint8)
    tenc = np.zeros((height, width, 3), dtype=np.uint8)
    span = t_end - t_start
    for key, i in latest.items():
        sae[key] = np.float32((int(t[i]) - t_start) / span)
        behi[key] = 1
        g = int(Fraction(255 * (t_end - int(t[i])), span) + Fraction(1, 2))  # half up
        tenc[key] = (0, g, 255) if on[i] else (255, g, 0)
    return acc, sae, behi, tenc


def e2vid_voxel(x, y, t, on, bins, width, height):
    """The E2VID algorithm (utils/inference_utils.py, events_to_voxel_grid) on float64 rows."""
    events = np.stack([t.astype(np.float64), x, y, on.astype(np.float64)], axis=1)
    grid = np.zeros((bins, height, width), np.float32).ravel()
    first, last = events[0, 0], events[-1, 0]
    span = last - first
    if span == 0:
        span = 1.0
    ts = (bins - 1) * (events[:, 0] - first) / span
    xs, ys = events[:, 1].astype(int), events[:, 2].astype(int)
    pols = events[:, 3].copy()
    pols[pols == 0] = -1
    tis = ts.astype(int)
    dts = ts - tis
    ok = tis < bins
    np.add.at(grid, xs[ok] + ys[ok] * width + tis[ok] * width * height, (pols * (1 - dts))[ok])
    ok = tis + 1 < bins
    np.add.at(grid, xs[ok] + ys[ok] * width + (tis[ok] + 1) * width * height, (pols * dts)[ok])
    return grid.reshape(bins, height, width)


def eros_reference(x, y, width, height, k, p):
    """A float64 surface updated exactly like the authors' EROS::update."""
    d = p ** (1.0 / k)
    half = k // 2
    surf = np.zeros((height, width), dtype=np.float64)
    for xi, yi in zip(x.tolist(), y.tolist(), strict=True):
        r0, r1 = max(yi - half, 0), min(yi + half + 1, height)
        c0, c1 = max(xi - half, 0), min(xi + half + 1, width)
        for r in range(r0, r1):
            for c in range(c0, c1):
                surf[r, c] *= d
        surf[yi, xi] = 255.0
    return surf


@settings(max_examples=80, deadline=None)
@given(event_sets())
def test_windowed_representations_match_reference(ev):
    x, y, t, p, on, width, height, t_start, t_end = ev
    copies = [a.copy() for a in (x, y, t, p)]
    acc, sae, behi, tenc = reference(x, y, t, on, width, height, t_start, t_end)
    args = (x, y, t, p, width, height, t_start, t_end)
    got_acc = R.accumulated_polarity(*args)
    got_sae = R.sae(*args)
    got_behi = R.behi(*args)
    got_tenc = R.tencode(*args)
    assert got_acc.dtype == np.int8 and np.array_equal(got_acc, acc)
    assert got_sae.dtype == np.float32 and np.array_equal(got_sae, sae)
    assert got_behi.dtype == np.uint8 and np.array_equal(got_behi, behi)
    assert got_tenc.dtype == np.uint8 and got_tenc.shape == (height, width, 3)
    assert np.array_equal(got_tenc, tenc)
    assert 0.0 <= got_sae.min() and got_sae.max() < 1.0
    for before, after in zip(copies, (x, y, t, p), strict=True):
        assert np.array_equal(before, after) and before.dtype == after.dtype


@settings(max_examples=80, deadline=None)
@given(event_sets(), st.integers(1, 6))
def test_voxel_grid_is_e2vid(ev, bins):
    x, y, t, p, on, width, height, t_start, t_end = ev
    inside = (t >= t_start) & (t < t_end)
    got = R.voxel_grid(x, y, t, p, width, height, t_start, t_end, bins=bins)
    assert got.dtype == np.float32 and got.shape == (bins, height, width)
    if not inside.any():
        assert not got.any()
        return
    want = e2vid_voxel(x[inside], y[inside], t[inside], on[inside], bins, width, height)
    assert np.array_equal(got, want)  # bit for bit, accumulation order included


@settings(max_examples=40, deadline=None)
@given(event_sets(), st.integers(1, 6), st.integers(2, 4))
def test_voxel_grid_on_threads_is_bit_identical(ev, bins, threads):
    x, y, t, p, on, width, height, t_start, t_end = ev
    inside = (t >= t_start) & (t < t_end)
    old = representations.PARALLEL_MIN_EVENTS
    representations.PARALLEL_MIN_EVENTS = 1  # every window goes to the threads
    try:
        got = R.voxel_grid(x, y, t, p, width, height, t_start, t_end, bins=bins,
                           threads=threads)
    finally:
        representations.PARALLEL_MIN_EVENTS = old
    if not inside.any():
        assert not got.any()
        return
    want = e2vid_voxel(x[inside], y[inside], t[inside], on[inside], bins, width, height)
    assert np.array_equal(got, want)


@pytest.mark.parametrize("where", [10, 400, 900])
def test_voxel_grid_on_threads_names_the_first_bad_event(where, monkeypatch):
    monkeypatch.setattr(representations, "PARALLEL_MIN_EVENTS", 1)
    n = 1000
    x = np.zeros(n, np.uint16)
    t = np.arange(n, dtype=np.int64)
    x[[where, where + 50]] = 9
    with pytest.raises(R.EventError, match=f"event {where}: x=9 is outside"):
        R.voxel_grid(x, x * 0, t, t % 2, 8, 4, 200, 800, threads=2)


def test_voxel_grid_bilinear_weights_by_hand():
    # t* = 4 (t - 0) / 8: the event at t=3 has t* = 1.5, half in bin 1, half in bin 2.
    x = np.array([0, 1, 0], np.uint16)
    y = np.zeros(3, np.uint16)
    t = np.array([0, 3, 8], np.int64)
    p = np.array([1, 0, 1], np.uint8)
    g = R.voxel_grid(x, y, t, p, 2, 1, 0, 100, bins=5)
    assert g[:, 0, 1].tolist() == [0, -0.5, -0.5, 0, 0]
    assert g[:, 0, 0].tolist() == [1, 0, 0, 0, 1]


def test_single_event_and_empty_window():
    x, y, t, p = (np.array([v], dt) for v, dt in
                  ((2, np.uint16), (1, np.uint16), (10, np.int64), (0, np.uint8)))
    tenc = R.tencode(x, y, t, p, 3, 2, 0, 20)
    assert tenc[1, 2].tolist() == [255, 128, 0]  # 255 * 10/20 = 127.5 rounds half up
    assert R.sae(x, y, t, p, 3, 2, 0, 20)[1, 2] == np.float32(0.5)
    assert R.voxel_grid(x, y, t, p, 3, 2, 0, 20)[0, 1, 2] == -1.0  # dT = 0: all in bin 0
    for f in (R.accumulated_polarity, R.sae, R.behi, R.tencode, R.voxel_grid):
        assert not f(x, y, t, p, 3, 2, 11, 20).any()  # the event is before the window
        assert not f(x, y, t, p, 3, 2, 0, 10).any()  # half-open: t_end excluded


def test_normalize_voxel_grid():
    g = np.zeros((2, 2, 2), np.float32)
    g[0, 0, 0], g[1, 1, 1], g[0, 1, 0] = 1.0, 3.0, -1.0
    keep = g.copy()
    out = R.normalize_voxel_grid(g)
    vals = np.array([1.0, -1.0, 3.0])
    mean, std = vals.mean(), vals.std(ddof=1)
    assert np.array_equal(g, keep)
    assert out[0, 0, 0] == np.float32((1 - mean) / std)
    assert out[1, 1, 1] == np.float32((3 - mean) / std)
    assert out[1, 0, 0] == 0 and out.dtype == np.float32
    assert not R.normalize_voxel_grid(np.zeros((1, 2, 2), np.float32)).any()


@st.composite
def eros_sets(draw):
    width = draw(st.integers(1, 12))
    height = draw(st.integers(1, 10))
    n = draw(st.integers(0, 60))
    x = np.array(draw(st.lists(st.integers(0, width - 1), min_size=n, max_size=n)), np.uint16)
    y = np.array(draw(st.lists(st.integers(0, height - 1), min_size=n, max_size=n)), np.uint16)
    k = draw(st.sampled_from([1, 3, 5, 7, 9]))
    p = draw(st.sampled_from([0.3, 0.05, 0.9]))
    return x, y, width, height, k, p, draw(st.integers(0, n))


@settings(max_examples=60, deadline=None)
@given(eros_sets())
def test_eros_matches_reference_and_chains(ev):
    x, y, width, height, k, p, split = ev
    ref = eros_reference(x, y, width, height, k, p)
    surface = R.ErosSurface(width, height, k=k, p=p)
    surface.update(x[:split], y[:split])
    surface.update(x[split:], y[split:])  # state carries across calls exactly
    assert np.array_equal(surface.frame(), np.rint(ref).astype(np.uint8))
    state = surface.state
    big = ref > 0.5
    assert np.array_equal(state[big], ref[big]) and not state[~big].any()
    # The functional form chains the same way and leaves its input state alone.
    f1, s1 = R.eros(x[:split], y[:split], width, height, k=k, p=p)
    s1_copy = s1.copy()
    f2, s2 = R.eros(x[split:], y[split:], width, height, k=k, p=p, state=s1)
    assert np.array_equal(s1, s1_copy)
    assert np.array_equal(f2, surface.frame()) and np.array_equal(s2, state)


def test_eros_by_hand():
    s = R.ErosSurface(5, 5, k=3, p=0.3)
    s.update(np.array([2, 3], np.uint16), np.array([2, 2], np.uint16))
    d = 0.3 ** (1 / 3)
    f = s.frame()
    assert f[2, 3] == 255 and f[2, 2] == round(255 * d)  # decayed once by its neighbour
    assert f[1, 1] == 0  # never set stays 0
    assert f[2, 4] == 0  # (4, 2) was in the second square but never set
    assert s.steps.dtype == np.uint8


@pytest.mark.parametrize("k, p", [(4, 0.3), (0, 0.3), (7, 1.0), (7, 0.0)])
def test_eros_bad_parameters(k, p):
    with pytest.raises(ConfigError):
        R.ErosSurface(10, 10, k=k, p=p)


def _ev(**over):
    ev = {"x": np.array([0, 1, 2], np.uint16), "y": np.array([0, 0, 1], np.uint16),
          "t": np.array([1, 2, 3], np.int64), "p": np.array([0, 1, 1], np.uint8)}
    ev.update(over)
    return ev["x"], ev["y"], ev["t"], ev["p"]


@pytest.mark.parametrize("over, words", [
    ({"x": np.array([0, 1, 3], np.uint16)}, ["event 2", "x=3"]),
    ({"x": np.array([0, -1, 2], np.int32)}, ["event 1", "x=-1"]),
    ({"y": np.array([0, 2, 0], np.int64)}, ["event 1", "y=2"]),
    ({"y": np.array([0, 0, 2], np.uint16)}, ["event 2", "y=2"]),
    ({"t": np.array([1, 3, 2], np.int64)}, ["event 2", "back in time"]),
    ({"p": np.array([0, 2, 1], np.uint8)}, ["event 1", "polarity 2"]),
    ({"p": np.array([0, -2, 1], np.int8)}, ["event 1", "polarity -2"]),
    ({"t": np.array([1.0, 2.0, 3.0])}, ["integer"]),
    ({"x": np.array([0, 1], np.uint16)}, ["one length"]),
])
def test_bad_events_name_the_event(over, words):
    with pytest.raises(R.EventError) as err:
        R.behi(*_ev(**over), 3, 2, 0, 10)
    assert isinstance(err.value, RenderInputError)
    for w in words:
        assert w in str(err.value)


WINDOWED = [R.accumulated_polarity, R.sae, R.behi, R.tencode, R.voxel_grid]


@pytest.mark.parametrize("fn", WINDOWED, ids=lambda f: f.__name__)
@pytest.mark.parametrize("field, value, words", [
    ("x", 64, "x=64 is outside"), ("y", 48, "y=48 is outside"),
    ("t", None, "back in time"), ("p", 2, "polarity 2"),
])
@pytest.mark.parametrize("where", [10, 400, 900])  # before, inside and after the window
def test_first_bad_event_is_named_wherever_it_falls(fn, field, value, words, where):
    """The window's events are checked by the kernel as it reads them, the others apart:
    the message names the first bad event of the whole arrays, before anything is written
    out of bounds (a second, later bad event is there to be ignored)."""
    rng = np.random.default_rng(where)
    n = 1000
    ev = {"x": rng.integers(0, 64, n).astype(np.uint16),
          "y": rng.integers(0, 48, n).astype(np.uint16),
          "t": np.arange(n, dtype=np.int64) * 10, "p": rng.integers(0, 2, n).astype(np.uint8)}
    for k in (where, where + 37):
        if field == "t":
            ev["t"][k] = ev["t"][k - 1] - 5
        else:
            ev[field][k] = value
    with pytest.raises(R.EventError) as err:
        fn(ev["x"], ev["y"], ev["t"], ev["p"], 64, 48, 2000, 8000)
    assert f"event {where}:" in str(err.value) and words in str(err.value)


def test_bad_window_and_bins():
    with pytest.raises(RenderInputError):
        R.sae(*_ev(), 3, 2, 5, 5)
    with pytest.raises(ConfigError):
        R.voxel_grid(*_ev(), 3, 2, 0, 5, bins=0)
    with pytest.raises(R.EventError, match="event 1"):
        R.ErosSurface(3, 2).update(np.array([0, 5]), np.array([0, 0]))


def test_scratch_reuse_across_sparse_and_dense_windows():
    # Few events take the sparse path (clear what the last window touched), many the dense
    # one; a reused scratch must give what a fresh call gives, whatever the sequence.
    rng = np.random.default_rng(11)
    width, height = 8, 6
    scratch = R.WindowScratch(width, height, ["acc", "sae", "behi", "tencode", "voxel"], 3)
    for n in (3, 40, 0, 5, 100, 2, 2, 11):
        x = rng.integers(0, width, n).astype(np.uint16)
        y = rng.integers(0, height, n).astype(np.uint16)
        t = np.sort(rng.integers(0, 50, n)).astype(np.int64)
        p = rng.integers(0, 2, n).astype(np.uint8)
        scratch.render(x, y, t, p, 0, 50)
        args = (x, y, t, p, width, height, 0, 50)
        assert np.array_equal(scratch.acc, R.accumulated_polarity(*args))
        assert np.array_equal(scratch.sae, R.sae(*args))
        assert np.array_equal(scratch.behi, R.behi(*args))
        assert np.array_equal(scratch.tencode, R.tencode(*args))
        assert np.array_equal(scratch.voxel, R.voxel_grid(*args, bins=3))
        assert (scratch.last == -1).all() and not scratch.count.any()


@pytest.mark.parametrize("p, dtype, width", [(0.3, np.uint8, 41), (0.3, np.uint8, 40),
                                             (0.8, np.uint8, 41), (0.9, np.uint16, 41)])
def test_eros_interior_paths_match_reference(p, dtype, width):
    # k = 7 away from the border takes the word-at-a-time path for one-byte counts below 128
    # (p = 0.3), the byte path otherwise (p = 0.8: 195 steps; p = 0.9: two-byte counts). A
    # word reaches one byte past the square, into the row padding at the right border (width
    # 40: no slack from rounding up to whole words).
    rng = np.random.default_rng(12)
    height = 23
    x = rng.integers(0, width, 1500).astype(np.uint16)
    y = rng.integers(0, height, 1500).astype(np.uint16)
    s = R.ErosSurface(width, height, k=7, p=p)
    s.update(x, y)
    assert s.steps.dtype == dtype
    ref = eros_reference(x, y, width, height, 7, p)
    assert np.array_equal(s.frame(), np.rint(ref).astype(np.uint8))
    big = ref > 0.5
    assert np.array_equal(s.state[big], ref[big]) and not s.state[~big].any()


@pytest.mark.parametrize("reprs", [["acc"], ["sae"], ["acc", "tencode"], ["voxel"]])
def test_scratch_of_a_subset_matches_fresh_calls(reprs):
    # Each subset keeps only the per-pixel scratch it needs (acc alone: the touched-pixel
    # marks appear with the first sparse window); results must not depend on that.
    rng = np.random.default_rng(13)
    width, height = 7, 5
    scratch = R.WindowScratch(width, height, reprs, 2)
    funcs = {"acc": R.accumulated_polarity, "sae": R.sae, "tencode": R.tencode,
             "voxel": lambda *a: R.voxel_grid(*a, bins=2)}
    for n in (60, 2, 0, 90, 3):
        x = rng.integers(0, width, n).astype(np.uint16)
        y = rng.integers(0, height, n).astype(np.uint16)
        t = np.sort(rng.integers(0, 40, n)).astype(np.int64)
        p = rng.integers(0, 2, n).astype(np.uint8)
        scratch.render(x, y, t, p, 0, 40)
        for name in reprs:
            got = scratch.voxel if name == "voxel" else getattr(scratch, name)
            assert np.array_equal(got, funcs[name](x, y, t, p, width, height, 0, 40)), name


def test_window_longer_than_int32_codes():
    # Windows of 2**30 us or more keep the latest event in int64 (2 (t - t_start) + on would
    # overflow int32); a reused scratch switches over and gives the definitions' values.
    x = np.array([0, 1, 1], np.uint16)
    y = np.zeros(3, np.uint16)
    on = np.array([True, False, True])
    t_start, t_end = -(2**31), 2**31 + 6
    t = np.array([-(2**31) + 5, 7, 2**31 + 5], np.int64)
    scratch = R.WindowScratch(2, 1, ["acc", "sae", "tencode"])
    scratch.render(x[:1], y[:1], np.array([3], np.int64), on[:1].view(np.uint8), 0, 10)
    scratch.render(x, y, t, on.view(np.uint8), t_start, t_end)
    assert scratch.last.dtype == np.int64
    acc, sae, _, tenc = reference(x, y, t, on, 2, 1, t_start, t_end)
    assert np.array_equal(scratch.acc, acc) and np.array_equal(scratch.sae, sae)
    assert np.array_equal(scratch.tencode, tenc)
