"""The QA page judges what the truth is held to: a recording with a perturbed extrinsic or
clock is flagged, one without is not, whatever the scene makes of the calibration's figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mmid.formats import release_layout as layout
from mmid.release.alignment import measure_alignment
from mmid.release.options import release_options
from mmid.release.qa import qa_markdown, recording_qa

H, W = 180, 320
BOUNDS = release_options({})["qa"]


def _sample(rng: np.random.Generator, shift: tuple[int, int], noise: float, seen: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """A reprojected depth with two boxes in front of a wall, and the SAE of its window: the
    boxes' outlines displaced by ``shift`` (x, y; a rotation of the extrinsic) fired last, in
    a band a few pixels wide, each side seen with probability ``seen`` (a dim scene shows
    fewer), plus noise events at any time of the window."""
    depth = np.full((H, W), 4.0, np.float32)
    sae = np.zeros((H, W), np.float32)
    for _ in range(2):
        x0, y0 = int(rng.integers(20, W - 100)), int(rng.integers(15, H - 70))
        w, h = int(rng.integers(30, 70)), int(rng.integers(25, 50))
        depth[y0:y0 + h, x0:x0 + w] = float(rng.uniform(1.0, 2.5))
        band = int(rng.integers(1, 3))
        xa, ya = x0 + shift[0], y0 + shift[1]
        for side in (np.s_[ya:ya + h, xa - band:xa + band],
                     np.s_[ya:ya + h, xa + w - band:xa + w + band],
                     np.s_[ya - band:ya + band, xa:xa + w],
                     np.s_[ya + h - band:ya + h + band, xa:xa + w]):
            if rng.random() < seen:
                sae[side] = 0.9
    noisy = rng.random((H, W)) < noise
    sae[noisy] = rng.random(int(noisy.sum()))
    return depth, sae


def _recording(root: Path, shift: tuple[int, int] = (0, 0), noise: float = 0.02,
               clocks: dict | None = None, n: int = 12, seen: float = 1.0) -> Path:
    rec = root / "rec"
    rng = np.random.default_rng(3)
    for cam in ("davis", "evk4"):
        d = rec / layout.sample_dir(cam)
        d.mkdir(parents=True)
        for i in range(n):
            depth, sae = _sample(rng, shift, noise, seen)
            np.savez(d / f"{i:06d}.npz", depth=depth, sae=sae)
        pq.write_table(pa.table({"valid_fraction": np.full(n, 0.9)}),
                       rec / layout.sample_table(cam))
    (rec / layout.SYNC).write_text(json.dumps({"reference": "d435i", "clocks": clocks or {
        "d435i": {"offset_us": 0, "drift": 0.0, "method": "reference"},
        "davis": _clock(-36000.0, -65e-6, 60.0),
        "evk4": _clock(144000.0, -36e-6, 300.0)}}))
    cal = {cam: {"refined": True, "flag": None,
                 # what the dim corridor's calibration reads at 0.06 deg of true error
                 "after": {"edge_alignment": 0.4, "edge_distance_px": 4.68}}
           for cam in ("davis", "evk4")}
    (rec / layout.CALIBRATION).write_text(json.dumps(cal))
    return rec


def _clock(offset_mid: float, drift: float, stated: float, off_by: float = 0.0) -> dict:
    """A sync.json entry whose evidence describes its own line (``off_by`` µs added to the
    mapping afterwards: a perturbed clock)."""
    t_mid = 16.5e6
    ev = {"peak": 0.95, "offset_mid_us": offset_mid, "t_mid_sensor_us": t_mid,
          "drift_ppm": drift * 1e6, "window_us": 500000.0, "windows_total": 9,
          "error_anywhere_stderr_us": stated}
    return {"offset_us": offset_mid - drift * t_mid + off_by, "drift": drift,
            "method": "gyro_xcorr", "evidence": ev, "override": False}


def test_measure_alignment_finds_the_shift_not_the_scene(tmp_path: Path) -> None:
    found = {}
    for shift, seen in (((0, 0), 1.0), ((2, -1), 1.0), ((0, 0), 0.5), ((-1, 2), 0.5)):
        rec = _recording(tmp_path / f"{shift}_{seen}", shift, seen=seen)
        a = found[shift, seen] = measure_alignment(rec, "davis")
        assert a.shift is not None, (shift, seen, a)
        assert abs(a.shift[0] - shift[0]) <= 0.35 and abs(a.shift[1] - shift[1]) <= 0.35, a
    # A dim scene (half the silhouettes without events): the distance is several times the
    # bright scene's at the same (zero) misalignment; the shift is not.
    assert found[(0, 0), 0.5].best_distance_px > 3 * found[(0, 0), 1.0].best_distance_px
    # Events that are noise only: no minimum to measure, and no guess.
    rec = _recording(tmp_path / "flat", seen=0.0, noise=0.3)
    assert measure_alignment(rec, "davis").shift is None


def test_qa_flags_perturbed_extrinsics_and_clocks_only(tmp_path: Path) -> None:
    meta = {"cameras": ["davis", "evk4"]}
    good = recording_qa(_recording(tmp_path / "good"), meta, BOUNDS)
    # The calibration's edge distance of 4.68 px is shown, no longer a flag.
    assert good["flags"] == [], good["flags"]
    assert good["calibration_error"]["davis"]["edge_distance_px"] == 4.68
    assert good["alignment_px"]["davis"] <= 0.5
    # 2 px: inside both bounds.
    slight = recording_qa(_recording(tmp_path / "slight", shift=(0, 2)), meta, BOUNDS)
    assert slight["flags"] == [], slight["flags"]

    # Bounds: DAVIS 3 px, EVK4 2.5 px (the truth's 0.5 / 1 px and the measure's own error).
    moved = recording_qa(_recording(tmp_path / "moved", shift=(4, 1)), meta, BOUNDS)
    assert any(f.startswith("davis: depth edges") for f in moved["flags"]), moved["flags"]
    assert any(f.startswith("evk4: depth edges") for f in moved["flags"]), moved["flags"]

    ref = {"offset_us": 0, "drift": 0.0, "method": "reference"}
    perturbed = {"d435i": ref, "davis": _clock(-36000.0, -65e-6, 60.0, off_by=500.0),
                 "evk4": _clock(144000.0, -36e-6, 300.0, off_by=-1500.0)}
    q = recording_qa(_recording(tmp_path / "clock", clocks=perturbed), meta, BOUNDS)
    assert [f.split(":")[0] for f in q["flags"]] == ["davis", "evk4"], q["flags"]
    assert all("from the line its evidence measured" in f for f in q["flags"])
    # Within the bound: 150 us on the DAVIS (bound 200) is not flagged.
    within = {**perturbed, "davis": _clock(-36000.0, -65e-6, 60.0, off_by=150.0),
              "evk4": _clock(144000.0, -36e-6, 300.0)}
    assert recording_qa(_recording(tmp_path / "within", clocks=within), meta,
                        BOUNDS)["flags"] == []
    # A mapping its evidence cannot show to be inside the bound.
    weak = {**within, "evk4": _clock(144000.0, -36e-6, 620.0)}
    q = recording_qa(_recording(tmp_path / "weak", clocks=weak), meta, BOUNDS)
    assert q["flags"] == ["evk4: stated clock uncertainty at the recording's ends 2 x 620 us "
                          "> 1000 us"]
    page = qa_markdown({"good": good, "moved": moved}, BOUNDS, "9.9.9", [])
    assert "| good |" in page and "1 of 2 recordings flagged." in page
    # A camera whose samples pin neither axis has no residual, and the page says why.
    blind = {**good, "alignment_px": {**good["alignment_px"], "davis": None},
             "alignment_unmeasured": {**good["alignment_unmeasured"], "davis": ["x", "y"]}}
    assert "davis n/a (the scene pins neither axis)" in qa_markdown({"blind": blind}, BOUNDS,
                                                                    "9.9.9", [])


def test_a_minimum_on_the_searchs_edge_is_a_shift_only_where_it_is_deep():
    from mmid.release.alignment import SEARCH_PX, best_shift

    n = 2 * SEARCH_PX + 1
    yy, xx = np.mgrid[0:n, 0:n] - SEARCH_PX
    # a slow trend of the scene: 0.2 px lower at the corner than unshifted
    trend = 3.0 + 0.0125 * (xx + yy)
    assert best_shift(trend) == (None, None)
    # a gross misalignment: the edges come 2 px closer at the edge of the search
    gross = 3.0 + 0.125 * (xx + yy)
    assert best_shift(gross) == (-SEARCH_PX, -SEARCH_PX)
    # an interior minimum is located as before
    bowl = 3.0 + 0.05 * ((xx - 2) ** 2 + (yy + 1) ** 2)
    assert best_shift(bowl) == (2.0, -1.0)


def test_sync_confidence_is_the_mappings_own_route():
    from mmid.release.qa import _sync_confidence

    clock = {"evidence": {"peak": 0.87, "gyro_route": {"peak": 0.62},
                          "gyro_drift_route": {"peak": 0.47}}}
    assert _sync_confidence(clock) == 0.87
    # without a peak of its own, the weakest route stands for it
    assert _sync_confidence({"evidence": {"a": {"peak": 0.6}, "b": {"peak": 0.4}}}) == 0.4


def test_a_minimum_that_only_some_samples_make_is_not_measured():
    """Ten samples of forty pull the pooled minimum to +4 px, just past the rise it must
    show; drawn again from the samples, about half the draws have too few of them to locate
    it (the demo's split office: seven samples of a quick pan, 4.2 px off a true 0.2 px). The
    same pull spread over every sample is located in every draw."""
    from mmid.release import alignment as al
    s = al.SEARCH_PX
    yy, xx = np.mgrid[-s:s + 1, -s:s + 1]

    def grid(x0: float, n: int, depth: float) -> np.ndarray:
        return n * (al.CAP_PX - depth * np.exp(-(np.hypot(xx - x0, yy) / 1.5) ** 2))

    rise = al._rise(grid(4, 1, 1.0)[s, :], s + 4)
    pull = 1.02 * al.MIN_RISE_PX * 40 / (10 * rise)
    counts = np.full(40, 200)
    few = np.array([grid(4, 200, pull)] * 10 + [grid(0, 200, 0.0)] * 30)
    assert al.best_shift(few.sum(axis=0) / counts.sum())[0] == 4.0
    assert al.located_share(few, counts)[0] < al.MIN_LOCATED
    assert al.pooled_alignment(few, counts).shift is None
    every = np.array([grid(4, 200, pull / 4)] * 40)
    assert al.located_share(every, counts) == (1.0, 1.0)
    assert al.pooled_alignment(every, counts).shift == (4.0, 0.0)


def _qa_row(session: str | None, drift: dict) -> dict:
    return {"session": session, "session_drift": drift, "sync_confidence": {},
            "calibration_error": {}, "alignment_px": {}, "alignment_unmeasured": {},
            "valid_density": {}, "flags": []}


def test_qa_lists_each_rig_session_of_several_recordings_with_its_drift() -> None:
    pooled = {"used": True, "pooled": ["a", "b"], "drift_ppm": 12.5, "drift_stderr_ppm": 0.8,
              "left_out_sigma": {}, "continuous_clock": {"used": False}}
    line = {**pooled, "pooled": ["c", "d", "e"], "left_out_sigma": {"e": 7.2},
            "continuous_clock": {"used": True, "members": ["c", "d"], "drift_ppm": -3.25,
                                 "drift_stderr_ppm": 0.02, "left_out_sigma": {}}}
    kept = {"used": False, "why": "7.2 sigma from the others"}
    qa = {"a": _qa_row("s1", {"davis": pooled}), "b": _qa_row("s1", {"davis": pooled}),
          "c": _qa_row("s2", {"evk4": line}), "d": _qa_row("s2", {"evk4": line}),
          "e": _qa_row("s2", {"evk4": kept}), "alone": _qa_row("alone", {})}
    text = qa_markdown(qa, BOUNDS, "0.0.1", [])
    rows = [r for r in text.splitlines() if r.startswith("| s1 ") or r.startswith("| s2 ")]
    assert rows[0] == ("| s1 | a, b | davis | +12.500 +/- 0.800 ppm of 2, offsets their own |")
    assert rows[1].startswith("| s2 | c, d, e | evk4 | ")
    assert "-3.250 +/- 0.020 ppm, one clock through 2 of them; left out: e" in rows[1]
    assert "own drift (7.2 sigma from the others)" in rows[1]
    assert "| alone |" not in text.split("Rig sessions")[1]
    # a release without sessions of several recordings has no such section
    assert "Rig sessions" not in qa_markdown({"alone": qa["alone"]}, BOUNDS, "0.0.1", [])
