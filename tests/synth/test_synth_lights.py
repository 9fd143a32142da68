"""Indoor light in the synthetic world: mains flicker and lights switched mid-recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmid.errors import ConfigError
from mmid.rig import load_rig
from mmid.synth import make_arrays
from mmid.synth.lights import Lights
from mmid.synth.spec import resolve_spec, row_spec

ROOT = Path(__file__).resolve().parents[2]
SCALE = {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05}


@pytest.fixture(scope="module")
def rig():
    return load_rig(ROOT / "calibration" / "rig.yaml")


def _make(rig, lights: dict, duration: float = 1.2):
    spec = {"id": "row_light", "seed": 3, "environment": "office", "duration_s": duration,
            "render_rate_hz": 200, "scale": SCALE, "lights": lights}
    return make_arrays(spec, rig)


def test_the_light_level_ripples_at_twice_the_mains_and_steps_at_switches():
    lt = Lights(flicker_hz=100.0, amplitude=0.2, phase=0.3, switch_s=(1.0, 2.0),
                off_level=0.25, ramp_s=0.005)
    t = np.linspace(0.0, 0.5, 50_001)
    spec = np.abs(np.fft.rfft(lt.level(t) - lt.level(t).mean()))
    assert np.fft.rfftfreq(t.size, t[1] - t[0])[np.argmax(spec)] == pytest.approx(100.0, abs=2)
    assert lt.level(t).max() == pytest.approx(0.25 + 0.75 * 1.2, abs=1e-3)  # the lamps ripple
    off = lt.level(np.linspace(1.01, 1.99, 1000))
    assert off.min() == pytest.approx(0.25, abs=1e-9) and off.max() == pytest.approx(0.25)
    assert lt.level(np.array(2.5)) > 0.25 + 0.5
    # a 20 ms exposure spans two ripple periods: its mean is the steady level
    assert lt.exposure_mean(0.4, 0.02) == pytest.approx(1.0, abs=1e-3)
    assert lt.substeps(0.0, 0.0025) >= 4 and Lights(0, 0, 0, (), 0.2, 0.005).steady


def test_flicker_fires_events_at_the_ripple_and_frames_see_its_exposure_mean(rig):
    steady = _make(rig, {})
    for mains in (50.0, 60.0):
        rec = _make(rig, {"flicker": 0.3, "mains_hz": mains})
        e = rec.events["davis"]
        assert e.t.size > 5 * steady.events["davis"].t.size
        t = rec.clocks["davis"].to_ref(e.t) - rec.t0_us
        h, _ = np.histogram(t, bins=np.arange(0, 1.2e6, 250))
        f = np.abs(np.fft.rfft(h - h.mean()))
        freq = np.fft.rfftfreq(h.size, 250e-6)
        # ON events as the light rises, OFF as it falls: twice per ripple period
        assert freq[np.argmax(f[10:]) + 10] == pytest.approx(4 * mains, abs=3)
    # colour frames at 30 Hz sample the 100 Hz ripple at drifting phases
    rec = _make(rig, {"flicker": 0.3, "mains_hz": 50.0})
    means = rec.frames["d435i_color"].images.reshape(len(rec.frames["d435i_color"].t), -1).mean(1)
    still = steady.frames["d435i_color"].images.reshape(len(means), -1).mean(1)
    assert np.std(means - still) > 2.0
    # the depth camera's own projector does not see the room's light
    assert np.array_equal(rec.frames["d435i_depth"].images, steady.frames["d435i_depth"].images)


def test_a_light_switched_off_and_on_darkens_the_frames_and_bursts_events(rig):
    rec = _make(rig, {"switch_s": [0.4, 0.8]})
    aps = rec.frames["davis"]
    tau = (aps.t_ref - rec.t0_us) * 1e-6
    level = aps.images.reshape(len(tau), -1).mean(1)
    dark = (tau > 0.45) & (tau < 0.78)
    lit = (tau < 0.38) | (tau > 0.85)
    assert level[dark].max() < 0.7 * level[lit].min()
    e = rec.events["evk4"]
    t = (rec.clocks["evk4"].to_ref(e.t) - rec.t0_us) * 1e-6
    near = [(np.abs(t - s) < 0.02).sum() for s in (0.4, 0.8)]
    calm = (np.abs(t - 0.6) < 0.02).sum()
    assert min(near) > 10 * max(calm, 1)


def test_a_rows_lights_cell_sets_the_lights_and_bad_cells_name_the_row():
    section = {"lights": {"mains_hz": 60.0}}
    spec = resolve_spec(row_spec(section, {"seed": 1, "lights": "flicker=0.2;switch_s=1.5,2"},
                                 "row_l"))
    assert spec["lights"] == {"mains_hz": 60.0, "flicker": 0.2, "switch_s": [1.5, 2.0],
                              "off_level": 0.2, "ramp_ms": 5.0}
    assert resolve_spec(row_spec(section, {"seed": 1, "lights": ""}, "row_l"))["lights"][
        "mains_hz"] == 60.0
    for cell, key in (("flicker=1.5", "flicker"), ("switch_s=9", "switch_s"),
                      ("glow=1", "glow"), ("flicker", "flicker")):
        with pytest.raises(ConfigError, match=key) as err:
            resolve_spec(row_spec({}, {"seed": 1, "lights": cell}, "row_l"))
        assert "row_l" in str(err.value)
