"""Release statistics (Table II) broken down by lighting and activity, from the sheet."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers.export_intermediates import make_intermediates

from mmid.export import export_recording
from mmid.formats.files import read_json
from mmid.release import build_release
from mmid.release.stats import UNSTATED, compute_stats, span_us

# (lighting, activity column, synthetic?) per recording
ROWS = {"rec_a": ("bright", None, True), "rec_b": ("dim", "people", False),
        "rec_c": ("dim", None, False), "rec_d": ("bright", "static", False)}


def _per_rec(n: int) -> dict:
    return {"duration_us": 1_000_000 * n, "rgb_images": 10 * n, "depth_images": 10 * n,
            "davis_frames": 5 * n, "davis_events": 100 * n, "evk4_events": 300 * n,
            "davis_imu_samples": n, "d435i_imu_samples": n, "davis_samples": n,
            "evk4_samples": n, "bytes": n}


def _sheet_rows() -> dict:
    rows = {}
    for rec, (lighting, activity, synth) in ROWS.items():
        row = {"id": rec, "source": "synth:ros1" if synth else f"raw/{rec}.bag",
               "environment": "office", "lighting": lighting}
        if activity:
            row["activity"] = activity
        rows[rec] = row
    return rows


def test_breakdown_by_lighting_and_activity():
    per_rec = {r: _per_rec(i + 1) for i, r in enumerate(ROWS)}  # a=1, b=2, c=3, d=4
    stats = compute_stats(per_rec, {r: "train" for r in ROWS}, _sheet_rows())
    assert set(stats["by_lighting"]) == {"bright", "dim"}
    assert stats["by_lighting"]["bright"]["recordings"] == 2
    assert stats["by_lighting"]["bright"]["duration_us"] == 5_000_000  # a + d
    assert stats["by_lighting"]["dim"]["evk4_events"] == 300 * 5  # b + c
    # a synthetic row without the column is static; a real one is not stated
    assert stats["by_activity"]["static"]["recordings"] == 2
    assert stats["by_activity"]["static"]["davis_frames"] == 5 * 5  # a + d
    assert stats["by_activity"]["people"]["depth_images"] == 20
    assert stats["by_activity"][UNSTATED]["davis_events"] == 300
    assert stats["total"]["duration_us"] == 10_000_000
    for name in ("by_lighting", "by_activity", "by_environment"):
        assert sum(v["recordings"] for v in stats[name].values()) == 4


def test_span_covers_events_and_frames(tmp_path):
    (tmp_path / "events").mkdir()
    (tmp_path / "frames").mkdir()
    (tmp_path / "events" / "davis.json").write_text(json.dumps(
        {"count": 3, "t0_us": 1_000, "t1_us": 9_000}))
    (tmp_path / "events" / "evk4.json").write_text(json.dumps(
        {"count": 0, "t0_us": None, "t1_us": None}))
    pq.write_table(pa.table({"index": np.arange(3), "t": np.array([500, 4_000, 8_000])}),
                   tmp_path / "frames" / "d435i_depth.parquet")
    files = {"events/davis.json": {}, "events/evk4.json": {},
             "frames/d435i_depth.parquet": {"rows": 3}}
    assert span_us(tmp_path, files) == 9_000 - 500
    assert span_us(tmp_path, {}) == 0


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    root = tmp_path_factory.mktemp("stats")
    rows = {}
    for seed, rec in enumerate(ROWS):
        kw = make_intermediates(root, rec, seed=seed)
        export_recording(**kw)
        shutil.copytree(kw["out_dir"], root / "release" / "recordings" / rec,
                        copy_function=os.link)
        lighting, activity, synth = ROWS[rec]
        rows[rec] = {**kw["row"], "lighting": lighting}
        if activity:
            rows[rec]["activity"] = activity
        if synth:
            rows[rec]["source"] = "synth:ros1"
    build_release("1", rows, root / "release" / "recordings", root / "release", {}, {})
    return root / "release"


def test_release_stats_and_card_carry_the_breakdown(release):
    stats = read_json(release / "stats.json")
    recs = stats["recordings"]
    assert all(recs[r]["duration_us"] > 0 for r in ROWS)
    bright = stats["by_lighting"]["bright"]
    assert bright["recordings"] == 2
    assert bright["duration_us"] == recs["rec_a"]["duration_us"] + recs["rec_d"]["duration_us"]
    assert bright["davis_events"] == recs["rec_a"]["davis_events"] + recs["rec_d"]["davis_events"]
    assert stats["by_activity"]["people"]["recordings"] == 1
    assert stats["by_activity"][UNSTATED]["recordings"] == 1
    people = stats["by_activity"]["people"]
    card = (release / "README.md").read_text()
    line = (f"| people | 1 | {people['duration_us'] / 1e6:.1f} | {people['rgb_images']} | "
            f"{people['depth_images']} | {people['davis_frames']} | {people['davis_events']} | "
            f"{people['evk4_events']} |")
    assert line in card and line in (release / "stats.md").read_text()
    assert "| lighting | recordings | duration (s) |" in card
    assert "| dim | 2 | " in card
