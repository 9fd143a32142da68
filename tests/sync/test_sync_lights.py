"""Clock sync under indoor light: a lamp switched mid-recording is no motion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mmid.config import load_config
from mmid.ingest import run_ingest
from mmid.sync import run_sync
from mmid.sync.signals import Series, light_changes, without
from mmid.synth import row_spec, run_synth

ROOT = Path(__file__).resolve().parents[2]


def test_light_changes_are_the_whole_scene_firing_at_once_not_motion():
    rng = np.random.default_rng(0)
    step = 1000.0
    t = np.arange(5000) * step
    # a head turn triples the rate for half a second; a switch at 2.0 s fires 40x for 5 ms
    rate = 400 + 800 * np.exp(-0.5 * ((t - 1.2e6) / 1.5e5) ** 2)
    rate[2000:2005] += 16_000
    counts = Series(rng.poisson(rate).astype(float), np.ones(t.size, bool), 0.0, step)
    found = light_changes(counts, 2000.0, 50_000.0, 4.0, 100_000.0)
    assert len(found) == 1 and found[0][0] < 2.0e6 < found[0][1] < 2.2e6
    cut = without(counts, found)
    assert not cut.valid[1950:2050].any() and cut.valid[:1800].all()
    # a robot starting from rest: two events a millisecond, then a quick pan to 2000
    rest = np.where(t < 1.0e6, 2.0, 2 + 2000 * np.clip((t - 1.0e6) / 6e4, 0, 1))
    quick = Series(rng.poisson(rest).astype(float), np.ones(t.size, bool), 0.0, step)
    assert light_changes(quick, 2000.0, 50_000.0, 4.0, 100_000.0) == []


def test_a_flickering_room_with_a_lamp_switched_off_and_on_syncs(tmp_path: Path) -> None:
    cfg = load_config({})
    row = {"seed": 7, "environment": "office", "lighting": "bright", "source": "synth:ros1",
           "lights": "flicker=0.15;switch_s=1.6,2.4"}
    spec = {**row_spec(cfg["synth"], row, "lamps"), "duration_s": 4.0, "render_rate_hz": 250.0,
            "scale": {"d435i_color": 0.1, "d435i_depth": 0.1, "davis": 0.6, "evk4": 0.2}}
    bag_dir = tmp_path / "bag"
    run_synth(spec, ROOT / "calibration" / "rig.yaml", bag_dir, tmp_path / "truth.npz",
              tmp_path / "truth.json")
    opts = dict(cfg["ingest"])
    ingest = tmp_path / "ingest"
    run_ingest(next(bag_dir.glob("*.bag")), ingest, opts)
    doc = run_sync(ingest, tmp_path / "sync.json", tmp_path / "sync.png", cfg["sync"],
                   {"davis": None, "evk4": None})
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["lights"]["switch_s"] == [1.6, 2.4] and truth["lights"]["flicker_hz"] == 100.0
    t = np.linspace(truth["t0_us"], truth["t1_us"], 51)
    for cam, bound_us in (("davis", 200.0), ("evk4", 1000.0)):
        est, true = doc["clocks"][cam], truth["clocks"][cam]
        t_sensor = (t - true["offset_us"]) / (1 + true["drift"])
        err = est["offset_us"] + (1 + est["drift"]) * t_sensor - t
        assert np.abs(err).max() <= bound_us, (cam, np.abs(err).max())
    # the switches were found, in the EVK4's clock, and left out of its routes to the gyro
    text = json.dumps(doc)
    assert "light_changes_left_out_us" in text
    evk4 = truth["clocks"]["evk4"]
    found = []
    for route in json.loads(text)["clocks"]["evk4"]["evidence"].values():
        if isinstance(route, dict) and "light_changes_left_out_us" in route:
            found = route["light_changes_left_out_us"]
    for s in (1.6, 2.4):
        t_switch = (truth["t0_us"] + s * 1e6 - evk4["offset_us"]) / (1 + evk4["drift"])
        assert sum(lo < t_switch < hi for lo, hi in found) == 1
    # and little else (the simulation's first instant fires many pixels too)
    assert sum(hi - lo for lo, hi in found) < 0.7e6
