"""Small intermediates written the way docs/ARCHITECTURE.md specifies them, for the
export/release/dataset tests (kept here so those tests do not depend on the other stages)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mmid.formats.files import sha256_file
from mmid.formats.sample_layout import sample_options
from mmid.render import SampleWriter, open_aligned, sample_members

CAM_SIZE = {"davis": (20, 16), "evk4": (24, 18)}  # (W, H), tiny stand-ins for speed
CLOCKS = {"d435i": (0.0, 0.0), "davis": (1234.0, 2e-5), "evk4": (-5678.0, -3e-5)}
REPRS = {"acc": np.int8, "sae": np.float32, "behi": np.uint8, "tencode": np.uint8,
         "eros": np.uint8, "voxel": np.float32}


def _pq(path: Path, cols: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(cols), path)


def make_intermediates(root: Path, rec: str, seed: int = 0, n_samples: int = 3,
                       cameras: tuple[str, ...] = ("davis", "evk4"), n_events: int = 4000,
                       polarity_pm1: bool = False, valid: float = 0.8,
                       session: str | None = None, write_bag: bool = True,
                       sample_opts: dict | None = None) -> dict:
    """Write work-style intermediates for one recording; return the export_recording kwargs.

    ``sample_opts``: the export options the render stage's sample files follow (defaults: all
    members, float32, the sparse representations deflated); pass the same as the kwargs' ``options`` to export them.
    """
    rng = np.random.default_rng(seed)
    w = root / "work" / rec
    ingest = w / "ingest"
    t_base = 1_000_000 + 1000 * seed
    for cam in cameras:
        W, H = CAM_SIZE[cam]
        t = np.sort(t_base + rng.integers(0, 300_000, n_events)).astype(np.int64)
        p = rng.integers(0, 2, n_events).astype(np.int8)
        if polarity_pm1:
            p = (2 * p - 1).astype(np.int8)
        else:
            p = p.astype(np.uint8)
        _pq(ingest / "events" / f"{cam}.parquet",
            {"t": t, "x": rng.integers(0, W, n_events).astype(np.uint16),
             "y": rng.integers(0, H, n_events).astype(np.uint16), "p": p})
        (ingest / "events" / f"{cam}.json").write_text(json.dumps(
            {"width": W, "height": H, "count": n_events, "t0_us": int(t[0]),
             "t1_us": int(t[-1]), "index_step_us": 1000}))
    for imu in ("d435i_imu", "davis_imu"):
        n = 60
        cols = {"t": (t_base + np.arange(n) * 5000).astype(np.int64),
                "t_record": (t_base + 300 + np.arange(n) * 5000).astype(np.int64)}
        for c in ("gx", "gy", "gz", "ax", "ay", "az"):
            cols[c] = rng.normal(size=n)
        _pq(ingest / "imu" / f"{imu}.parquet", cols)
    frames = {"d435i_color": ((12, 16, 3), np.uint8), "d435i_depth": ((12, 16), np.uint16),
              "davis": ((16, 20), np.uint8)}
    n_frames = n_samples + 1
    (ingest / "frames").mkdir(parents=True, exist_ok=True)
    (ingest / "camera_info").mkdir(parents=True, exist_ok=True)
    for stream, (shape, dt) in frames.items():
        arr = rng.integers(0, 200, (n_frames, *shape)).astype(dt)
        np.save(ingest / "frames" / f"{stream}.npy", arr)
        _pq(ingest / "frames" / f"{stream}.parquet",
            {"index": np.arange(n_frames, dtype=np.int64),
             "t": (t_base + np.arange(n_frames) * 33_333).astype(np.int64),
             "t_record": (t_base + 500 + np.arange(n_frames) * 33_333).astype(np.int64)})
        (ingest / "camera_info" / f"{stream}.json").write_text(json.dumps(
            {"width": shape[1], "height": shape[0], "K": [[10, 0, 8], [0, 10, 6], [0, 0, 1]],
             "D": [0, 0, 0, 0, 0], "distortion_model": "plumb_bob", "frame_id": stream}))
    (ingest / "report.json").write_text(json.dumps({"topics": {}, "drops": []}))

    sync = {"reference": "d435i", "clocks": {}}
    for name, (off, drift) in CLOCKS.items():
        entry = {"offset_us": off, "drift": drift,
                 "method": "reference" if name == "d435i" else "gyro_xcorr"}
        if name != "d435i":
            # Shaped like mmid.sync's evidence: a peak height, per route for the EVK4.
            evidence = ({"peak": 0.9, "peak_ratio": 2.0} if name == "davis" else
                        {"route_davis": {"peak": 0.7}, "route_gyro": {"peak": 0.95}})
            entry.update(evidence=evidence, override=False)
        sync["clocks"][name] = entry
    (w / "sync.json").write_text(json.dumps(sync))

    session = session or rec
    calib_json = root / "work" / "calib" / session / "calibration.json"
    calib_json.parent.mkdir(parents=True, exist_ok=True)
    calib = {}
    for cam in ("davis", "evk4"):
        W, H = CAM_SIZE[cam]
        calib[cam] = {"width": W, "height": H, "K": [[20, 0, W / 2], [0, 20, H / 2], [0, 0, 1]],
                      "D": [0, 0, 0, 0, 0], "T_cam_ref": np.eye(4).tolist(),
                      "T_cam_ref_prior": np.eye(4).tolist(), "refined": True, "flag": None,
                      "before": {"reprojection_px": 2.0}, "after": {"reprojection_px": 0.4}}
    calib_json.write_text(json.dumps(calib))

    for cam in cameras:
        W, H = CAM_SIZE[cam]
        a = w / "aligned" / cam
        a.mkdir(parents=True)
        depth = rng.uniform(0.5, 5.0, (n_samples, H, W)).astype(np.float32)
        depth[rng.random(depth.shape) > valid] = 0
        np.save(a / "depth.npy", depth)
        np.save(a / "rgb.npy", rng.integers(0, 255, (n_samples, H, W, 3)).astype(np.uint8))
        t_ref = (t_base + 33_333 * (1 + np.arange(n_samples))).astype(np.int64)
        _pq(a / "samples.parquet",
            {"sample": np.arange(n_samples, dtype=np.int64), "t_ref": t_ref,
             "t_cam": t_ref - 1000, "depth_frame": np.arange(1, n_samples + 1),
             "rgb_frame": np.arange(1, n_samples + 1),
             "valid_fraction": (depth > 0).mean(axis=(1, 2)).astype(np.float64)})
        # the render stage's sample files, written by its SampleWriter from random frames
        # (kept in render_frames/ for the tests to compare against)
        opts = sample_options(sample_opts, list(REPRS))
        r, truth = w / "render" / cam, w / "render_frames" / cam
        r.mkdir(parents=True)
        truth.mkdir(parents=True)
        stacks = {}
        for name, dt in REPRS.items():
            shape = {"tencode": (n_samples, H, W, 3), "voxel": (n_samples, 5, H, W)}.get(
                name, (n_samples, H, W))
            if name == "acc":
                stacks[name] = rng.integers(-1, 2, shape).astype(dt)
            elif np.dtype(dt).kind == "f":
                stacks[name] = rng.random(shape).astype(dt)
            else:
                stacks[name] = rng.integers(0, 255, shape).astype(dt)
            np.save(truth / f"{name}.npy", stacks[name])
        aligned = open_aligned(a, opts["aligned"], n_samples)
        writer = SampleWriter(r, aligned, opts)
        for i in range(n_samples):
            writer(i, {name: st[i] for name, st in stacks.items()})
        members = sample_members(aligned, W, H, 5, opts)
        for rows in aligned.values():
            rows.close()
        (r / "files.json").write_text(json.dumps(writer.entries))
        (r / "meta.json").write_text(json.dumps(
            {"window_us": 33333, "bins": 5, "t_end_us": (t_ref - 1000).tolist(),
             "members": members, "sample_options": opts,
             "aligned_index_sha256": sha256_file(a / "samples.parquet"),
             "representations": {n: {"convention": f"{n} convention"} for n in REPRS}}))
        shutil.copyfile(a / "samples.parquet", r / "samples.parquet")  # as render keeps it
    bag = root / "raw" / f"{rec}.bag"
    if write_bag:
        bag.parent.mkdir(parents=True, exist_ok=True)
        bag.write_bytes(rng.bytes(4096))
    row = {"id": rec, "source": str(bag), "environment": ["corridor", "office", "classroom"][
        seed % 3], "lighting": "bright", "split": None}
    return {"rec_id": rec, "row": row, "ingest_dir": ingest, "sync_json": w / "sync.json",
            "calib_json": calib_json, "aligned_dir": w / "aligned", "render_dir": w / "render",
            "bag": bag, "out_dir": w / "export", "options": dict(sample_opts or {}),
            "cameras": list(cameras)}
