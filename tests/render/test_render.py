"""The streaming renderer equals the pure functions on whole arrays, window by window."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmid import render as R
from mmid.cli import main as cli_main
from mmid.dataset import read_sample
from mmid.errors import ConfigError, MmidError, RenderInputError
from mmid.formats.file_entries import describe_file
from mmid.render import run_render, sample_options

W, H = 9, 7  # small, so every window has events on the border
OFFSETS = {"davis": (-1500.0, 2e-4), "evk4": (700.0, -1e-4)}  # (offset_us, drift)


def to_sensor(t_ref, cam):
    off, drift = OFFSETS[cam]
    return np.rint((np.asarray(t_ref, np.float64) - off) / (1.0 + drift)).astype(np.int64)


def random_events(rng, n, t_lo, t_hi, ties=True):
    t = np.sort(rng.integers(t_lo, t_hi, n))
    if ties:  # duplicate a few timestamps, same pixel too
        t = np.sort(np.concatenate([t, t[: n // 10]]))
    m = t.size
    x = rng.integers(0, W, m).astype(np.uint16)
    y = rng.integers(0, H, m).astype(np.uint16)
    if ties:
        x[1::7], y[1::7] = x[0::7][: x[1::7].size], y[0::7][: y[1::7].size]
    p = rng.integers(0, 2, m).astype(np.uint8)
    return x, y, t.astype(np.int64), p


def write_ingest(root: Path, events: dict, depth_t: np.ndarray, row_group: int = 13,
                 step: int = 250) -> tuple[Path, Path]:
    """A tiny ingest dir per docs/ARCHITECTURE.md, and its sync.json."""
    ingest = root / "ingest"
    (ingest / "events").mkdir(parents=True)
    (ingest / "frames").mkdir()
    for cam, (x, y, t, p) in events.items():
        table = pa.table({"t": pa.array(t, pa.int64()), "x": pa.array(x, pa.uint16()),
                          "y": pa.array(y, pa.uint16()), "p": pa.array(p, pa.uint8())})
        pq.write_table(table, ingest / "events" / f"{cam}.parquet", row_group_size=row_group,
                       compression="zstd")
        t0 = int(t[0]) if t.size else 0
        t1 = int(t[-1]) if t.size else 0
        edges = t0 + step * np.arange((t1 - t0) // step + 2)
        np.save(ingest / "events" / f"{cam}.index.npy",
                np.searchsorted(t, edges, side="left").astype(np.int64))
        (ingest / "events" / f"{cam}.json").write_text(json.dumps(
            {"width": W, "height": H, "count": int(t.size), "t0_us": t0, "t1_us": t1,
             "index_step_us": step}))
    pq.write_table(pa.table({"index": pa.array(np.arange(depth_t.size), pa.int64()),
                             "t": pa.array(depth_t, pa.int64()),
                             "t_record": pa.array(depth_t + 5, pa.int64())}),
                   ingest / "frames" / "d435i_depth.parquet")
    clocks = {"d435i": {"offset_us": 0, "drift": 0.0, "method": "reference"}}
    for cam in events:
        clocks[cam] = {"offset_us": OFFSETS[cam][0], "drift": OFFSETS[cam][1], "method": "test"}
    sync = root / "sync.json"
    sync.write_text(json.dumps({"reference": "d435i", "clocks": clocks}))
    return ingest, sync


def _stack(cam_dir, name, n):
    """Member ``name`` of a camera's sample files, stacked over the samples."""
    return np.stack([read_sample(cam_dir / f"{i:06d}.npz", [name])[name] for i in range(n)])


def expected(x, y, t, p, t_end, window_us, opts):
    """Each window from the pure functions on the whole arrays; EROS from the recording start."""
    out = {r: [] for r in R.REPRESENTATIONS}
    surface = R.ErosSurface(W, H, opts.get("eros_k", 7), opts.get("eros_p", 0.3))
    done = 0
    bins = opts.get("voxel_bins", 5)
    for te in t_end.tolist():
        ts = te - window_us
        args = (x, y, t, p, W, H, ts, te)
        out["acc"].append(R.accumulated_polarity(*args))
        out["sae"].append(R.sae(*args))
        out["behi"].append(R.behi(*args))
        out["tencode"].append(R.tencode(*args))
        out["voxel"].append(R.voxel_grid(*args, bins=bins))
        upto = int(np.searchsorted(t, te, side="left"))
        surface.update(x[done:upto], y[done:upto])
        done = max(done, upto)
        out["eros"].append(surface.frame())
    return {r: np.stack(v) if v else None for r, v in out.items()}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), period=st.integers(300, 1500),
       window=st.sampled_from([None, 100, 2500]), row_group=st.sampled_from([1, 5, 17, 1000]),
       k=st.sampled_from([3, 7]))
def test_streamed_equals_whole_array(tmp_path_factory, seed, period, window, row_group, k):
    rng = np.random.default_rng(seed)
    tmp = tmp_path_factory.mktemp("r")
    depth_t = 10_000 + period * np.arange(8) + rng.integers(0, 50, 8)
    # Events start before the first window (EROS must still see them) and end inside the
    # last windows; a quiet stretch leaves some windows empty.
    ev = {cam: random_events(rng, 160, 7_000, 10_000 + period * 6) for cam in OFFSETS}
    x, y, t, p = ev["evk4"]
    quiet = (t > 10_000 + period * 2) & (t < 10_000 + period * 4)
    ev["evk4"] = (x[~quiet], y[~quiet], t[~quiet], p[~quiet])
    ingest, sync = write_ingest(tmp, ev, depth_t, row_group=row_group)
    opts = {"window_us": window, "eros_k": k, "voxel_bins": 3}
    out, figs = tmp / "render", tmp / "qa"
    summary = run_render(ingest, sync, None, out, figs, opts, ["davis", "evk4"])
    for cam, (x, y, t, p) in ev.items():
        t_end = to_sensor(depth_t, cam)
        L = window if window is not None else int(np.median(np.diff(depth_t)))
        want = expected(x, y, t, p, t_end, L, opts)
        meta = json.loads((out / cam / "meta.json").read_text())
        assert meta["window_us"] == L and meta["t_end_us"] == t_end.tolist()
        for r in R.REPRESENTATIONS:
            got = _stack(out / cam, r, depth_t.size)
            assert got.dtype == want[r].dtype and np.array_equal(got, want[r]), (cam, r)
        assert summary[cam]["samples"] == depth_t.size
        assert (figs / f"preview_{cam}.png").stat().st_size > 0


def test_outputs_are_deterministic_and_documented(tmp_path):
    rng = np.random.default_rng(3)
    depth_t = 5_000 + 1000 * np.arange(5)
    ev = {"davis": random_events(rng, 300, 4_000, 9_500)}
    ingest, sync = write_ingest(tmp_path, ev, depth_t)
    digests = []
    for run in ("a", "b"):
        out = tmp_path / run / "render"
        run_render(ingest, sync, None, out, tmp_path / run / "qa",
                   {"representations": ["voxel", "sae"]}, ["davis"],
                   {"representations": ["sae", "voxel"], "aligned": []})
        assert sorted(p.name for p in (out / "davis").iterdir()) == \
            [*(f"{i:06d}.npz" for i in range(5)), "files.json", "meta.json"]
        digests.append({p.name: p.read_bytes() for p in (out / "davis").iterdir()}
                       | {"png": (tmp_path / run / "qa" / "preview_davis.png").read_bytes()})
    assert digests[0] == digests[1]
    meta = json.loads((tmp_path / "a" / "render" / "davis" / "meta.json").read_text())
    assert meta["window_us"] == 1000 and meta["tencode_channels"] == "RGB"
    assert meta["representations"]["voxel"]["shape"] == [5, 5, H, W]
    # every member (the JSON's keys sorted), the sparse ones' length null; files.json is what
    # the files are
    assert sorted(meta["members"]) == ["frame_shape", "sae", "support", "voxel"]
    assert meta["members"]["voxel"] == {"dtype": "float32", "shape": [5, None]}
    assert "support" in meta["conventions"]
    files = json.loads((tmp_path / "a" / "render" / "davis" / "files.json").read_text())
    for name, entry in files.items():
        assert entry == describe_file(tmp_path / "a" / "render" / "davis" / name, name)
    assert meta["parameters"]["eros_decay"] == pytest.approx(0.3 ** (1 / 7))
    assert "half-open" in meta["conventions"]["window"]
    assert not list(tmp_path.glob("a/.*tmp*"))


def test_bad_event_names_file_and_row_and_leaves_nothing(tmp_path):
    rng = np.random.default_rng(4)
    x, y, t, p = random_events(rng, 50, 0, 5_000, ties=False)
    x[37] = W  # outside the sensor
    ingest, sync = write_ingest(tmp_path, {"evk4": (x, y, t, p)}, 1000 + 1000 * np.arange(4))
    with pytest.raises(RenderInputError, match=r"evk4\.parquet row 37: x=9"):
        run_render(ingest, sync, None, tmp_path / "render", tmp_path / "qa", {}, ["evk4"])
    assert not (tmp_path / "render").exists() and not (tmp_path / "qa").exists()
    assert not list(tmp_path.glob(".render*"))


def test_bad_options(tmp_path):
    ingest, sync = write_ingest(tmp_path, {"evk4": random_events(np.random.default_rng(5), 20,
                                                                 0, 3000)},
                                np.array([1000, 2000]))
    for opts in ({"representations": ["nope"]}, {"eros_k": 4}, {"window_us": 0},
                 {"preview_sample": 7}, {"wat": 1}):
        with pytest.raises(ConfigError):
            run_render(ingest, sync, None, tmp_path / "render", tmp_path / "qa", opts, ["evk4"])
    # the export options a sample file follows: stored members must be rendered, and only
    # floating-point members change dtype
    for opts, samples, match in (
            ({"representations": ["acc"]}, {"representations": ["acc", "sae"]}, "not rendered"),
            ({}, {"dtypes": {"acc": "float16"}}, "only floating-point"),
            ({}, {"dtypes": {"depth": "float16"}}, "only floating-point"),
            ({}, {"dtypes": {"nope": "float16"}}, "not a sample member")):
        with pytest.raises(ConfigError, match=match):
            run_render(ingest, sync, None, tmp_path / "render", tmp_path / "qa", opts, ["evk4"],
                       samples)
    assert not (tmp_path / "render").exists()


def test_sample_options_normalise_and_check():
    reprs = list(R.REPRESENTATIONS)
    base = sample_options({}, reprs)
    # every member deflated, in file order
    assert base["deflate"] == ["depth", "rgb", "acc", "sae", "behi", "tencode", "eros", "voxel"]
    assert sample_options({"deflate": ["voxel", "eros", "acc", "rgb", "sae", "tencode", "behi",
                                       "depth"]}, reprs) == base
    stored = sample_options({"deflate": [], "deflate_level": 3}, reprs)
    assert stored["deflate"] == [] and stored["deflate_level"] is None  # the level changes nothing
    assert sample_options({"deflate": []}, reprs) == stored
    assert sample_options(stored, reprs) == stored  # the workflow passes them on again
    # members a file does not hold are no reason to differ
    assert sample_options({"representations": ["eros"], "deflate": ["voxel"]},
                          reprs)["deflate_level"] is None
    assert sample_options({"deflate_level": 3}, reprs)["deflate_level"] == 3
    assert sample_options(base, reprs) == base  # idempotent
    for bad, match in (({"deflate": ["nope"]}, "not sample members"),
                       ({"deflate_level": 13}, "levels 1-12"), ({"deflate_level": 0}, "levels 1-12")):
        with pytest.raises(ConfigError, match=match):
            sample_options(bad, reprs)


def test_sample_files_hold_the_aligned_rows_then_the_representations(tmp_path):
    rng = np.random.default_rng(7)
    depth_t = np.array([1000, 2000, 3000])
    ingest, sync = write_ingest(tmp_path, {"evk4": random_events(rng, 60, 0, 3500)}, depth_t)
    aligned = tmp_path / "aligned" / "evk4"
    aligned.mkdir(parents=True)
    depth = rng.random((3, H, W), dtype=np.float32)
    rgb = rng.integers(0, 255, (3, H, W, 3), dtype=np.uint8)
    np.save(aligned / "depth.npy", depth)
    np.save(aligned / "rgb.npy", rgb)
    pq.write_table(pa.table({"sample": np.arange(3)}), aligned / "samples.parquet")
    out = tmp_path / "render"
    run_render(ingest, sync, tmp_path / "aligned", out, tmp_path / "qa", {}, ["evk4"],
               {"dtypes": {"sae": "float16"}, "deflate": ["rgb", "acc", "sae", "behi",
                                                         "tencode", "voxel"]})
    # the samples' table kept beside the files, for export (the aligned arrays are temp)
    assert (out / "evk4" / "samples.parquet").read_bytes() == \
        (aligned / "samples.parquet").read_bytes()
    for i in range(3):
        with zipfile.ZipFile(out / "evk4" / f"{i:06d}.npz") as zf:
            deflated = [i.filename for i in zf.infolist()
                        if i.compress_type == zipfile.ZIP_DEFLATED]
        assert deflated == ["rgb.npy", "support.npy", "acc.npy", "sae.npy", "behi.npy",
                            "tencode.npy", "voxel.npy"]
        with np.load(out / "evk4" / f"{i:06d}.npz") as z:
            assert z.files == ["depth", "rgb", "support", "frame_shape", *R.REPRESENTATIONS]
            # the sparse members at their support, eros dense
            n = z["support"].size
            assert z["frame_shape"].tolist() == [H, W] and 0 < n < H * W
            assert z["acc"].shape == (n,) and z["tencode"].shape == (n, 3)
            assert z["voxel"].shape == (5, n) and z["eros"].shape == (H, W)
            # the depth in 0.1-mm steps: within half a step of reproject's float metres
            assert z["depth"].dtype == np.uint32
            np.testing.assert_array_equal(z["depth"], np.rint(depth[i].astype(np.float64) * 1e4))
            np.testing.assert_array_equal(z["rgb"], rgb[i])
    meta = json.loads((out / "evk4" / "meta.json").read_text())
    assert meta["members"]["depth"] == {"dtype": "uint32", "shape": [H, W]}
    assert "0.1 mm" in meta["conventions"]["depth"]
    assert meta["sample_options"]["dtypes"] == {"sae": "float16"}
    assert meta["representations"]["sae"]["dtype"] == "float16"
    assert "stored as float16" in meta["representations"]["sae"]["convention"]
    assert "stored as" not in meta["representations"]["voxel"]["convention"]
    np.save(aligned / "rgb.npy", rgb[:2])
    with pytest.raises(MmidError, match=r"evk4/rgb\.npy: 2 samples"):
        run_render(ingest, sync, tmp_path / "aligned", tmp_path / "r2", tmp_path / "qa2", {},
                   ["evk4"])


def test_cli(tmp_path, capsys):
    rng = np.random.default_rng(6)
    ingest, sync = write_ingest(tmp_path, {"evk4": random_events(rng, 40, 0, 4000)},
                                np.array([1000, 2000, 3000]))
    cfg = tmp_path / "config.yaml"
    cfg.write_text("cameras: [evk4]\nrender:\n  voxel_bins: 2\n  representations: [acc, eros]\n"
                   "export:\n  representations: [acc, eros]\n")
    out = tmp_path / "w" / "render"
    assert cli_main(["render", str(ingest), str(sync), str(out), "--config", str(cfg)]) == 0
    assert _stack(out / "evk4", "acc", 3).shape == (3, H, W)
    assert (tmp_path / "w" / "qa" / "preview_evk4.png").exists()
    assert "evk4: 3 samples" in capsys.readouterr().out


def test_preview_panels_colour_as_the_paper():
    from mmid.render import preview_panel

    acc = preview_panel("acc", np.array([[-1, 0, 1]], np.int8))
    np.testing.assert_array_equal(acc[0], [[0, 0, 255], [255, 255, 255], [255, 0, 0]])
    vox = preview_panel("voxel", np.array([[[0.0, 2.0]], [[0.0, 2.0]]], np.float32))
    np.testing.assert_array_equal(vox[0], [[255, 255, 255], [255, 0, 0]])
    assert preview_panel("behi", np.array([[0, 1]], np.uint8))[0, 1].tolist() == [255] * 3
    assert preview_panel("sae", np.zeros((2, 2), np.float32)).shape == (2, 2, 3)
