"""The view both event cameras share, which the EVK4's event-rate route correlates over."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mmid.errors import SyncInputError
from mmid.rig import CameraModel, load_rig, rotation_from_rpy_deg
from mmid.sync.inputs import EventStream
from mmid.sync.views import seen_by, shared_views

ROOT = Path(__file__).resolve().parents[2]


def _camera(w: int, h: int, f: float, d: tuple[float, ...] = ()) -> CameraModel:
    return CameraModel(w, h, np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]]),
                       np.array(d or (0.0,) * 5))


def test_a_camera_sees_all_of_itself_and_a_narrower_one_sees_its_middle():
    wide, narrow = _camera(200, 100, 100.0), _camera(200, 100, 200.0)
    assert seen_by(wide, wide, np.eye(3)).all()
    assert seen_by(narrow, wide, np.eye(3)).all()
    m = seen_by(wide, narrow, np.eye(3))
    # half the focal length: the middle half of each axis
    cols, rows = np.flatnonzero(m.any(axis=0)), np.flatnonzero(m.any(axis=1))
    assert (cols.min(), cols.max()) == (50, 149) and (rows.min(), rows.max()) == (25, 74)


def test_a_turned_camera_shares_the_side_it_turned_to():
    a = _camera(200, 100, 100.0)
    # b turned 30 deg about the vertical axis: the rotation takes a's rays into b's frame
    rot_b_a = rotation_from_rpy_deg([0.0, 30.0, 0.0]).T
    m = seen_by(a, a, rot_b_a)
    shared_cols = np.flatnonzero(m.all(axis=0))
    lost_cols = np.flatnonzero(~m.any(axis=0))
    assert shared_cols.size and lost_cols.size
    # one side kept, the other lost, the border where tan(45 - 30) * f sits from the centre
    assert (shared_cols.max() < lost_cols.min()) or (lost_cols.max() < shared_cols.min())
    border = lost_cols.min() if shared_cols.max() < lost_cols.min() else lost_cols.max()
    assert abs(abs(border - 99.5) - 100.0 * np.tan(np.radians(15.0))) <= 1.5


def test_strong_distortion_does_not_fold_far_rays_into_the_image():
    # k1 < 0 turns back beyond its border radius: rays well outside b would land inside
    b = _camera(100, 100, 100.0, (-0.5, 0.0, 0.0, 0.0, 0.0))
    a = _camera(400, 400, 40.0)
    m = seen_by(a, b, np.eye(3))
    assert not m[0, 0] and not m[-1, -1] and m[200, 200]
    ys, xs = np.nonzero(m)
    assert xs.min() > 100 and xs.max() < 300 and ys.min() > 100 and ys.max() < 300


def test_the_rigs_evk4_lies_inside_the_davis_view():
    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    views = shared_views(rig, {"davis": (346, 260), "evk4": (320, 180)})
    assert views["davis"].shape == (260, 346) and views["evk4"].shape == (180, 320)
    # the EVK4 (65 x 40 deg) sees nothing the DAVIS (68 x 54 deg) does not; the DAVIS's
    # top and bottom rows (floor, ceiling) are its own
    assert views["evk4"].mean() > 0.99
    assert 0.4 < views["davis"].mean() < 0.8
    assert not views["davis"][0].any() and not views["davis"][-1].any()
    assert views["davis"][130, 173]


def test_an_event_stream_in_a_view_keeps_its_pixels_events(tmp_path: Path):
    t = np.arange(10, dtype=np.int64) * 100
    x = np.array([0, 1, 2, 3, 0, 1, 2, 3, 0, 1], np.uint16)
    y = np.zeros(10, np.uint16)
    path = tmp_path / "events.parquet"
    pq.write_table(pa.table({"t": t, "x": x, "y": y, "p": np.ones(10, np.uint8)}), path,
                   row_group_size=4)
    view = np.array([[True, False, True, False]])
    s = EventStream.from_parquet(path, view)
    assert np.concatenate(list(s.chunks())).tolist() == [0, 200, 400, 600, 800]
    assert s.count == 10 and s.span == (0.0, 900.0)
    with pytest.raises(SyncInputError, match="row group 0.*outside the 3x1 sensor"):
        list(EventStream.from_parquet(path, view[:, :3]).chunks())


def _ingest(root: Path, xy: dict[str, tuple[int, int]]) -> Path:
    """A small ingest directory whose events all sit at one pixel per camera."""
    from helpers.sync_recordings import make_recording

    rec = make_recording(7, duration_s=5.0, davis_k=150_000.0, evk4_k=450_000.0)
    ingest = root / "ingest"
    for name, imu in (("d435i_imu", rec["ref"]), ("davis_imu", rec["davis"])):
        (ingest / "imu").mkdir(parents=True, exist_ok=True)
        t = imu.t.astype(np.int64)
        cols = {"t": t, "t_record": t + 1500}
        cols.update({k: imu.gyro[:, i] for i, k in enumerate(("gx", "gy", "gz"))})
        cols.update({k: np.zeros(t.size) for k in ("ax", "ay", "az")})
        pq.write_table(pa.table(cols), ingest / "imu" / f"{name}.parquet")
    (ingest / "events").mkdir()
    for cam, size in (("davis", (346, 260)), ("evk4", (320, 180))):
        t = np.concatenate(list(rec[f"{cam}_events"].chunks()))
        n = t.size
        pq.write_table(pa.table({"t": t, "x": np.full(n, xy[cam][0], np.uint16),
                                 "y": np.full(n, xy[cam][1], np.uint16),
                                 "p": np.ones(n, np.uint8)}),
                       ingest / "events" / f"{cam}.parquet", row_group_size=500_000)
        (ingest / "events" / f"{cam}.json").write_text(
            json.dumps({"width": size[0], "height": size[1]}))
    return ingest


def test_run_sync_takes_the_shared_view_and_every_event_where_the_view_fails(tmp_path: Path):
    from mmid.sync import run_sync

    rig = ROOT / "calibration" / "rig.yaml"
    inside = _ingest(tmp_path / "inside", {"davis": (173, 130), "evk4": (160, 90)})
    doc = run_sync(inside, tmp_path / "a.json", tmp_path / "a.png", {}, {}, rig)
    view = doc["clocks"]["evk4"]["evidence"]["event_rate_view"]
    assert view["mode"] == "shared" and 0.4 < view["pixels_shared"]["davis"] < 0.8
    # Every DAVIS event on a pixel the EVK4 does not see: the shared view has no DAVIS rate,
    # so its route fails, and every event's is taken, saying why.
    outside = _ingest(tmp_path / "outside", {"davis": (0, 0), "evk4": (160, 90)})
    doc = run_sync(outside, tmp_path / "b.json", tmp_path / "b.png", {}, {}, rig)
    view = doc["clocks"]["evk4"]["evidence"]["event_rate_view"]
    assert view["mode"] == "whole" and view["why"].startswith("the shared view's evidence")
    assert run_sync(outside, tmp_path / "c.json", tmp_path / "c.png",
                    {"event_rate_view": "whole"}, {}, rig)["clocks"] == doc["clocks"] | {
        "evk4": {**doc["clocks"]["evk4"], "evidence": {
            **doc["clocks"]["evk4"]["evidence"], "event_rate_view": {"mode": "whole"}}}}


def test_mmid_sync_takes_the_configs_rig(tmp_path: Path):
    from mmid.cli import main as cli_main

    ingest = _ingest(tmp_path, {"davis": (173, 130), "evk4": (160, 90)})
    cfg = tmp_path / "config.yaml"
    cfg.write_text(f"calibration: {ROOT / 'calibration' / 'rig.yaml'}\n")
    out = tmp_path / "sync.json"
    assert cli_main(["sync", str(ingest), str(out), "--config", str(cfg)]) == 0
    ev = json.loads(out.read_text())["clocks"]["evk4"]["evidence"]
    assert ev["event_rate_view"]["mode"] == "shared"
    assert cli_main(["sync", str(ingest), str(out)]) == 0
    ev = json.loads(out.read_text())["clocks"]["evk4"]["evidence"]
    assert ev["event_rate_view"] == {"mode": "whole", "why": "no rig given"}
