"""Spilled arrays: a recording's long arrays on disk give the same bytes as in memory."""

from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mmid.rig import load_rig
from mmid.synth import run_synth, spill
from mmid.synth.recording import make_arrays
from mmid.synth.spill import SpilledArray, column
from mmid.synth.truth import write_npz
from mmid.synth.writer import write_bag

RIG = Path(__file__).resolve().parents[2] / "calibration" / "rig.yaml"
TINY = {"id": "sp", "seed": 4, "environment": "office", "activity": "people",
        "duration_s": 0.6, "render_rate_hz": 200,
        "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.15, "evk4": 0.05}}


@pytest.fixture
def small_windows(monkeypatch):
    """Windows of a few hundred bytes, so every read and every npz member crosses several."""
    monkeypatch.setattr(spill, "WINDOW_BYTES", 700)


def _spilled(tmp_path: Path, a: np.ndarray, name: str = "a") -> SpilledArray:
    col = column(tmp_path, name, a.shape[1:], a.dtype)
    for k in range(0, len(a), 7):
        col.append(a[k:k + 7])
    out = col.finish()
    assert isinstance(out, SpilledArray)
    return out


def test_a_spilled_array_reads_back_what_was_appended(tmp_path, small_windows):
    rng = np.random.default_rng(1)
    a = rng.integers(0, 255, (100, 5, 3), dtype=np.uint8)
    s = _spilled(tmp_path, a)
    assert s.shape == a.shape and s.size == a.size and len(s) == 100 and s.nbytes == a.nbytes
    np.testing.assert_array_equal(np.asarray(s), a)
    np.testing.assert_array_equal(s[-1], a[-1])
    for lo, hi in ((0, 3), (95, 100), (40, 90), (10, 10), (-5, None)):
        np.testing.assert_array_equal(s[lo:hi], a[lo:hi])
    np.testing.assert_array_equal(np.stack(list(s)), a)
    assert len(s[200:300]) == 0
    with pytest.raises(IndexError):
        s[::2]
    # One row appended alone, and a column of scalars.
    t = column(tmp_path, "t", (), np.int64)
    t.append(np.int64(5))
    t.append(np.arange(3))
    np.testing.assert_array_equal(np.asarray(t.finish()), [5, 0, 1, 2])


def test_in_memory_columns_are_plain_arrays():
    col = column(None, "x", (2,), np.float32)
    assert col.finish().shape == (0, 2)
    col = column(None, "x", (2,), np.float32)
    col.append(np.ones((3, 2)))
    col.append(np.zeros(2))
    out = col.finish()
    assert isinstance(out, np.ndarray) and out.dtype == np.float32 and out.shape == (4, 2)


def test_a_streamed_npz_has_the_bytes_numpy_writes(tmp_path, small_windows):
    """write_npz streams each member; the file is byte for byte what np.lib.format.write_array
    in one piece gives (so spilled and in-memory truth files are the same bytes)."""
    rng = np.random.default_rng(2)
    arrays = {"depth": rng.random((40, 6, 5)).astype(np.float32),
              "mask": rng.random((40, 6, 5)) < 0.3, "t": np.arange(40, dtype=np.int64),
              "empty": np.zeros((0, 4), np.uint16)}
    write_npz(tmp_path / "mem.npz", arrays)
    spilled = {k: _spilled(tmp_path, v, k) if len(v) else v for k, v in arrays.items()}
    write_npz(tmp_path / "spill.npz", spilled)
    assert (tmp_path / "mem.npz").read_bytes() == (tmp_path / "spill.npz").read_bytes()
    # and the members are what numpy itself writes
    with zipfile.ZipFile(tmp_path / "mem.npz") as zf:
        for k, v in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, v, allow_pickle=False)
            assert zf.read(f"{k}.npy") == buf.getvalue()
    with np.load(tmp_path / "spill.npz") as z:
        for k, v in arrays.items():
            np.testing.assert_array_equal(z[k], v)


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_a_spilled_recording_is_the_in_memory_one(tmp_path, small_windows):
    """make_arrays with a spill directory holds no long array in memory and gives the same
    arrays, the same bag and the same truth as in memory; run_synth leaves no spill behind
    and removes a killed run's."""
    rig = load_rig(RIG)
    mem = make_arrays(TINY, rig)
    (tmp_path / "spill").mkdir()
    disk = make_arrays(TINY, rig, spill=tmp_path / "spill")
    long_arrays = [*(f.images for f in disk.frames.values()), *disk.truth_depth.values(),
                   *disk.dynamic.values(), *(getattr(e, f) for e in disk.events.values()
                                             for f in "txyp")]
    assert all(isinstance(a, SpilledArray) for a in long_arrays)
    for name, f in mem.frames.items():
        np.testing.assert_array_equal(np.asarray(disk.frames[name].images), f.images)
    for cam, e in mem.events.items():
        for f in "txyp":
            np.testing.assert_array_equal(np.asarray(getattr(disk.events[cam], f)),
                                          getattr(e, f))
    for cam in mem.truth_depth:
        np.testing.assert_array_equal(np.asarray(disk.truth_depth[cam]), mem.truth_depth[cam])
    _, counts_mem = write_bag(mem, tmp_path / "mem" / "bag")
    _, counts_disk = write_bag(disk, tmp_path / "disk" / "bag")
    assert counts_mem == counts_disk
    assert _digest(tmp_path / "mem") == _digest(tmp_path / "disk")

    out = tmp_path / "run"
    stale = out / ".bag.spill-killed"
    stale.mkdir(parents=True)
    (stale / "events_evk4_t.bin").write_bytes(b"\0" * 64)
    run_synth(dict(TINY), RIG, out / "bag", out / "truth.npz", out / "truth.json")
    assert sorted(p.name for p in out.iterdir()) == ["bag", "truth.json", "truth.npz"]
    assert _digest(out / "bag") == _digest(tmp_path / "mem" / "bag")
