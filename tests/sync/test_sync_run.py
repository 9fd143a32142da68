"""run_sync end to end on a small ingest directory; loud failures and manual overrides."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers.sync_recordings import T0_US, make_recording, mid_error_us

from mmid.cli import main as cli_main
from mmid.errors import SyncEvidenceWeak, SyncInputError
from mmid.sync import Check, ClockMap, GateFailure, Imu, load_sync, run_sync, synchronize


def _write_imu(path: Path, imu: Imu) -> None:
    n = imu.t.size
    path.parent.mkdir(parents=True, exist_ok=True)
    t = imu.t.astype(np.int64)
    cols = {"t": t, "t_record": t + 1500}
    cols.update({k: imu.gyro[:, i] for i, k in enumerate(("gx", "gy", "gz"))})
    cols.update({k: np.zeros(n) for k in ("ax", "ay", "az")})
    pq.write_table(pa.table(cols), path)


def _write_events(path: Path, stream) -> None:
    t = np.concatenate(list(stream.chunks()))
    n = t.size
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table({"t": t, "x": np.zeros(n, np.uint16), "y": np.zeros(n, np.uint16),
                             "p": np.ones(n, np.uint8)}), path, row_group_size=500_000,
                   compression="zstd")


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    rec = make_recording(7, duration_s=5.0, davis_k=150_000.0, evk4_k=450_000.0)
    ingest = tmp_path_factory.mktemp("rec") / "ingest"
    _write_imu(ingest / "imu" / "d435i_imu.parquet", rec["ref"])
    _write_imu(ingest / "imu" / "davis_imu.parquet", rec["davis"])
    _write_events(ingest / "events" / "davis.parquet", rec["davis_events"])
    _write_events(ingest / "events" / "evk4.parquet", rec["evk4_events"])
    return ingest, rec


def test_run_sync_outputs_and_cli(recording: tuple[Path, dict], tmp_path: Path) -> None:
    ingest, rec = recording
    out, fig = tmp_path / "sync.json", tmp_path / "qa" / "sync.png"
    doc = run_sync(ingest, out, fig, {}, {"davis": None, "evk4": ""})
    assert json.loads(out.read_text()) == doc
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    clocks = load_sync(out)
    assert set(clocks) == {"d435i", "davis", "evk4"} and clocks["d435i"] == ClockMap(0.0, 0.0)
    assert abs(mid_error_us(clocks["davis"], rec["clocks"]["davis"], rec["span"])) < 300
    assert abs(mid_error_us(clocks["evk4"], rec["clocks"]["evk4"], rec["span"])) < 1500
    davis = doc["clocks"]["davis"]
    assert davis["method"] == "gyro_xcorr" and davis["override"] is False
    for key in ("peak", "sharpness_per_ms2", "peak_ratio", "window_spread_us", "residual_us"):
        assert key in davis["evidence"]
    assert doc["clocks"]["evk4"]["evidence"]["loop_closure_us"] is not None
    # Same inputs, same bytes, through the command line as well.
    out2 = tmp_path / "again.json"
    assert cli_main(["sync", str(ingest), str(out2), "--figure", str(tmp_path / "f.png")]) == 0
    assert out2.read_bytes() == out.read_bytes()


def _still(seed: int, duration_s: float = 6.0) -> tuple[Imu, Imu]:
    """Two IMUs at rest: bias and noise only."""
    rng = np.random.default_rng(seed)
    tr = T0_US + np.arange(0, duration_s * 1e6, 5000.0)
    td = T0_US + np.arange(0, duration_s * 1e6, 1000.0)
    return (Imu(tr, 0.01 + rng.normal(0, 0.004, (tr.size, 3))),
            Imu(td - 250_000.0, -0.02 + rng.normal(0, 0.01, (td.size, 3))))


def test_weak_evidence_fails_unless_manual(tmp_path: Path) -> None:
    ref, davis = _still(3)
    ingest = tmp_path / "rec_still" / "ingest"
    _write_imu(ingest / "imu" / "d435i_imu.parquet", ref)
    _write_imu(ingest / "imu" / "davis_imu.parquet", davis)
    out, fig = tmp_path / "sync.json", tmp_path / "sync.png"
    with pytest.raises(SyncEvidenceWeak) as err:
        run_sync(ingest, out, fig, {}, {"davis": None, "evk4": None})
    msg = str(err.value)
    assert str(ingest) in msg and "too little motion" in msg and "sync.failed.png" in msg
    assert not out.exists() and not fig.exists() and (tmp_path / "sync.failed.png").exists()
    doc = run_sync(ingest, out, fig, {}, {"davis": -250_000, "evk4": None})
    davis = doc["clocks"]["davis"]
    assert davis["override"] is True and "davis_offset_us=-250000" in davis["override_reason"]
    assert "too little motion" in davis["override_reason"]
    assert load_sync(out)["davis"] == ClockMap(-250_000.0, 0.0)
    assert fig.exists() and not (tmp_path / "sync.failed.png").exists()


def test_periodic_motion_is_ambiguous() -> None:
    """A head nodding at a steady rhythm matches itself one period away: refused."""
    rng = np.random.default_rng(5)
    tr = T0_US + np.arange(0, 10e6, 5000.0)
    td = T0_US + np.arange(0, 10e6, 1000.0)

    def gyro(t: np.ndarray) -> np.ndarray:
        w = np.sin(2 * np.pi * 0.8 * (t - T0_US) / 1e6)
        return np.stack([w, 0.2 * w, np.zeros_like(w)], 1) + rng.normal(0, 0.005, (t.size, 3))

    res = synchronize(Imu(tr, gyro(tr)), Imu(td - 40_000.0, gyro(td)), None, None, {})
    assert any(f.check is Check.PEAK_RATIO for f in res.failures), res.failures


def test_bad_manual_offset_is_named() -> None:
    ref, davis = _still(4)
    with pytest.raises(SyncInputError, match="manual davis offset 'abc'"):
        synchronize(ref, davis, None, None, {}, {"davis": "abc"})


def test_gate_failures_are_values_that_render_as_before() -> None:
    f = GateFailure(Check.PEAK_HEIGHT, "peak height 0.144 < 0.7")
    assert str(f) == "peak height 0.144 < 0.7"
    assert str(f.of("davis", "davis: gyro |omega|")) == \
        "davis (davis: gyro |omega|): peak height 0.144 < 0.7"
    assert str(f.of("evk4")) == "evk4: peak height 0.144 < 0.7"
    assert f.of("davis").check is Check.PEAK_HEIGHT


@pytest.mark.parametrize("options, checks, drift_source", [
    # Only the uncertainty at the ends fails: the windows' drift stands beside the manual offset.
    ({"max_error_stderr_us": 1.0}, {Check.MAPPING_UNCERTAINTY}, "windows"),
    # The line's residual fails: the drift is not trusted either.
    ({"max_residual_us": 1.0}, {Check.RESIDUAL}, "none (set to 0)"),
])
def test_manual_offset_keeps_the_drift_only_where_the_line_holds(options, checks,
                                                                 drift_source) -> None:
    rec = make_recording(4, duration_s=6.0)
    est = synchronize(rec["ref"], rec["davis"], None, None, options)
    assert {f.check for f in est.failures if f.clock == "davis"} >= checks, est.failures
    res = synchronize(rec["ref"], rec["davis"], None, None, options, {"davis": 1.0})
    assert res.failures == []
    davis = res.doc["clocks"]["davis"]
    assert davis["override"] is True and davis["drift_source"] == drift_source
    assert (davis["drift"] != 0.0) == (drift_source == "windows")
    # The reason lists the estimate's failures as the log showed them, less the clock's name.
    assert davis["override_reason"].endswith(
        "; the estimate had: " + "; ".join(f.message for f in est.failures))
