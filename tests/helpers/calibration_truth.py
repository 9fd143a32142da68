"""Synthetic recordings through ingest with the truth of their extrinsics, for the calibration tests and bench_calibrate."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mmid.calibrate.geometry import rotation_between_rays
from mmid.calibrate.images import depth_edges
from mmid.rig import make_transform, rotation_angle_deg

synth = pytest.importorskip("mmid.synth.recording")


RIG_PATH = "calibration/rig.yaml"


SPEC = {"id": "calib_test", "seed": 3, "environment": "corridor", "duration_s": 0.6,
        "render_rate_hz": 300.0}


FAST: dict = {}  # the defaults: what the pipeline runs


def write_ingest(rec, root):
    """The recording in the ingest layout of docs/ARCHITECTURE.md, and its true sync.json."""
    ing = root / "ingest"
    for sub in ("frames", "events", "camera_info", "imu"):
        (ing / sub).mkdir(parents=True)
    for name, fs in rec.frames.items():
        np.save(ing / "frames" / f"{name}.npy", fs.images)
        t = fs.t.astype(np.int64)
        pq.write_table(pa.table({"index": np.arange(t.size, dtype=np.int64), "t": t,
                                 "t_record": t}), ing / "frames" / f"{name}.parquet")
    for name, e in rec.events.items():
        pq.write_table(pa.table({"t": e.t, "x": e.x, "y": e.y, "p": e.p}),
                       ing / "events" / f"{name}.parquet", row_group_size=100_000)
        (ing / "events" / f"{name}.json").write_text(json.dumps(
            {"width": e.width, "height": e.height, "count": int(e.t.size),
             "t0_us": int(e.t[0]), "t1_us": int(e.t[-1])}))
    imu = rec.imu["d435i_imu"]
    t = imu.t.astype(np.int64)
    g, a = imu.samples.gyro, imu.samples.accel
    pq.write_table(pa.table({"t": t, "t_record": t, "gx": g[:, 0], "gy": g[:, 1], "gz": g[:, 2],
                             "ax": a[:, 0], "ay": a[:, 1], "az": a[:, 2]}),
                   ing / "imu" / "d435i_imu.parquet")
    (ing / "camera_info" / "d435i_depth.json").write_text(json.dumps(
        {**rec.cameras["d435i_depth"].to_dict(), "depth_scale_m": 0.001}))
    sync_json = root / "sync.json"
    sync_json.write_text(json.dumps({"reference": "d435i", "clocks": {
        k: {"offset_us": c.offset_us, "drift": c.drift} for k, c in rec.clocks.items()}}))
    return ing, sync_json


def _edge_error_px(rec, cam, t_est):
    """Mean pixel distance between D435i depth-edge points projected with the estimate and
    with the true extrinsics (every third depth frame)."""
    dcam, m = rec.cameras["d435i_depth"], rec.cameras[cam]
    t_true, t_ref_depth = rec.T_cam_ref(cam), rec.T_rig_sensor["d435i_depth"]
    rays = dcam.rays()
    errs = []
    for d_mm in rec.frames["d435i_depth"].images[::3]:
        d = d_mm.astype(np.float64) * 0.001
        iv, iu = np.nonzero(depth_edges(d))
        p = rays[iv, iu] * d[iv, iu, None] @ t_ref_depth[:3, :3].T + t_ref_depth[:3, 3]
        a, _ = m.project(p @ t_est[:3, :3].T + t_est[:3, 3])
        b, _ = m.project(p @ t_true[:3, :3].T + t_true[:3, 3])
        inside = (b[:, 0] >= 0) & (b[:, 0] < m.width) & (b[:, 1] >= 0) & (b[:, 1] < m.height)
        errs.append(np.linalg.norm(a - b, axis=1)[inside])
    return float(np.mean(np.concatenate(errs)))


def rotation_only_best(rec, cam, t_prior):
    """The best rotation-only correction of the prior, as a T_cam_ref: the rotation about the
    camera centre that best maps the depth points seen with the prior onto the truth (Kabsch
    over every third depth frame). A perturbed translation it cannot see leaves about t/z."""
    dcam, t_ref_depth, t_true = (rec.cameras["d435i_depth"], rec.T_rig_sensor["d435i_depth"],
                                 rec.T_cam_ref(cam))
    a, b = [], []
    for d_mm in rec.frames["d435i_depth"].images[::3]:
        d = d_mm.astype(np.float64) * 0.001
        p = dcam.rays()[d > 0] * d[d > 0, None] @ t_ref_depth[:3, :3].T + t_ref_depth[:3, 3]
        a.append(p @ t_prior[:3, :3].T + t_prior[:3, 3])
        b.append(p @ t_true[:3, :3].T + t_true[:3, 3])
    r = rotation_between_rays(np.concatenate(a), np.concatenate(b))
    return make_transform(r, np.zeros(3)) @ t_prior


def _rotation_only_floor_deg(rec, cam, t_prior):
    best = rotation_only_best(rec, cam, t_prior)
    return rotation_angle_deg(best[:3, :3] @ rec.T_cam_ref(cam)[:3, :3].T)

