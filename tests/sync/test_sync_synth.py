"""End to end on a tiny synthetic recording: mmid.synth bag -> mmid.ingest -> mmid.sync."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.config import load_config
from mmid.ingest import run_ingest
from mmid.sync import load_sync, run_sync, sample_times
from mmid.synth import run_synth

ROOT = Path(__file__).resolve().parents[2]


def test_synthetic_bag_to_sync(tmp_path: Path) -> None:
    cfg = load_config({})
    # Three seconds at reduced resolution keep this cheap; the accuracy targets themselves
    # are tested on the longer recordings of test_sync_accuracy.py.
    spec = {**cfg["synth"], "id": "tiny", "seed": 3, "environment": "office",
            "lighting": "bright", "bag_format": "ros1", "duration_s": 3.0,
            "render_rate_hz": 250.0,
            "scale": {"d435i_color": 0.1, "d435i_depth": 0.1, "davis": 0.6, "evk4": 0.2}}
    bag_dir = tmp_path / "bag"
    run_synth(spec, ROOT / "calibration" / "rig.yaml", bag_dir, tmp_path / "truth.npz",
              tmp_path / "truth.json")
    opts = dict(cfg["ingest"])
    opts["required_streams"] = sorted(set(opts.get("required_streams", [])) | {
        "davis", "evk4", "d435i_color", "d435i_depth", "d435i_imu"})
    ingest = tmp_path / "ingest"
    run_ingest(next(bag_dir.glob("*.bag")), ingest, opts)

    doc = run_sync(ingest, tmp_path / "sync.json", tmp_path / "sync.png", cfg["sync"],
                   {"davis": None, "evk4": None})
    truth = json.loads((tmp_path / "truth.json").read_text())["clocks"]
    clocks = load_sync(tmp_path / "sync.json")
    t_imu = pq.read_table(ingest / "imu" / "d435i_imu.parquet", columns=["t"]).column("t")
    t_mid = 0.5 * (t_imu[0].as_py() + t_imu[-1].as_py())
    for name, tol in (("davis", 300.0), ("evk4", 2000.0)):
        true = truth[name]
        est = clocks[name]
        t_s = (t_mid - true["offset_us"]) / (1 + true["drift"])
        err = est.offset_us + est.drift * t_s - (true["offset_us"] + true["drift"] * t_s)
        assert abs(err) <= tol, (name, err, doc["clocks"][name])

    s = sample_times(ingest, clocks, ["davis", "evk4"])
    n = s["sample"].size
    assert n > 60 and np.array_equal(s["depth_frame"], np.arange(n))
    assert (s["rgb_frame"] >= 0).all()  # colour and depth share their frame times
    back = clocks["davis"].to_ref(s["t_davis"])
    assert np.abs(back - s["t_ref"]).max() <= 1
