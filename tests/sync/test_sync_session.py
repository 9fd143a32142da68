"""The rig session's drift (mmid.sync.session): pooled over the session's recordings, each
member's own offset kept, a member far from the rest left out, a session of one left as it
was; and against truth on synthetic sessions whose recordings share their crystals."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_sync_synth_accuracy import errors_us, synth_imu_pair, synth_imus  # noqa: I001

from mmid.errors import SyncInputError
from mmid.formats.files import dumps_json
from mmid.sync import pool_session, run_session_sync, synchronize
from mmid.sync.options import DEFAULT_OPTIONS
from mmid.sync.session import MAX_SESSION_SIGMA

OPTS = dict(DEFAULT_OPTIONS)


def _entry(drift_ppm: float, stderr_ppm: float, offset_mid: float = 1000.0,
           t_mid: float = 5e6, offset_se: float = 20.0, half: float = 2.5e6) -> dict:
    drift = drift_ppm * 1e-6
    return {"offset_us": round(offset_mid - drift * t_mid, 3), "drift": round(drift, 12),
            "method": "gyro_xcorr", "override": False,
            "evidence": {"drift_fit_ppm": drift_ppm, "drift_fit_stderr_ppm": stderr_ppm,
                         "drift_ppm": drift_ppm, "drift_stderr_ppm": stderr_ppm,
                         "drift_from": "windows", "offset_mid_us": offset_mid,
                         "t_mid_sensor_us": t_mid, "offset_stderr_us": offset_se,
                         "half_span_us": half,
                         "error_anywhere_stderr_us": round(float(np.hypot(
                             offset_se, stderr_ppm * 1e-6 * half)), 2)}}


def _doc(davis: dict, evk4: dict | None = None) -> dict:
    clocks = {"d435i": {"offset_us": 0, "drift": 0.0, "method": "reference"}, "davis": davis}
    if evk4 is not None:
        clocks["evk4"] = evk4
    return {"reference": "d435i", "clocks": clocks}


def test_the_pooled_drift_is_the_inverse_variance_mean_through_each_own_middle() -> None:
    docs = {"a": _doc(_entry(10.0, 2.0, 1000.0, 4e6)), "b": _doc(_entry(14.0, 4.0, -300.0, 9e6)),
            "c": _doc(_entry(12.0, 2.0, 50.0, 2e6))}
    out = pool_session(docs, {**OPTS, "drift_prior_ppm": 0.0})
    w = np.array([1 / 4, 1 / 16, 1 / 4])
    mean = float(np.sum(w * [10.0, 14.0, 12.0]) / w.sum())
    for rec, mid, t_mid in (("a", 1000.0, 4e6), ("b", -300.0, 9e6), ("c", 50.0, 2e6)):
        e = out[rec]["clocks"]["davis"]
        assert e["drift"] * 1e6 == pytest.approx(mean, abs=1e-6)
        # the mapping passes through the recording's own middle offset
        assert e["offset_us"] + e["drift"] * t_mid == pytest.approx(mid, abs=1e-3)
        ev = e["evidence"]
        assert ev["drift_from"] == "session" and ev["session_drift"]["used"]
        assert ev["session_drift"]["pooled"] == ["a", "b", "c"]
        assert ev["session_drift"]["own"]["drift_ppm"] == docs[rec]["clocks"]["davis"][
            "evidence"]["drift_ppm"]
        se = ev["drift_stderr_ppm"]
        assert se == pytest.approx(1 / np.sqrt(w.sum()) * max(1.0, ev["session_drift"][
            "birge_ratio"]), rel=1e-3)
        assert ev["error_anywhere_stderr_us"] == pytest.approx(np.hypot(20.0, se * 2.5), abs=0.01)
    # the inputs are not touched
    assert docs["a"]["clocks"]["davis"]["evidence"]["drift_from"] == "windows"


def test_members_that_scatter_beyond_their_errors_widen_the_pooled_error() -> None:
    tight = {r: _doc(_entry(d, 1.0)) for r, d in (("a", 10.0), ("b", 10.5), ("c", 9.5))}
    wide = {r: _doc(_entry(d, 1.0)) for r, d in (("a", 10.0), ("b", 13.0), ("c", 7.0))}
    se_t, se_w = (pool_session(d, OPTS)["a"]["clocks"]["davis"]["evidence"]["drift_stderr_ppm"]
                  for d in (tight, wide))
    assert se_t == pytest.approx(1 / np.sqrt(3), rel=1e-2)
    assert se_w == pytest.approx(1 / np.sqrt(3) * 3.0, rel=1e-2)  # the Birge ratio, 3


def test_a_member_far_from_the_rest_keeps_its_own_drift() -> None:
    docs = {"a": _doc(_entry(10.0, 1.0)), "b": _doc(_entry(10.4, 1.0)),
            "c": _doc(_entry(9.8, 1.0)), "odd": _doc(_entry(40.0, 1.0))}
    out = pool_session(docs, OPTS)
    odd = out["odd"]["clocks"]["davis"]
    assert odd["drift"] == docs["odd"]["clocks"]["davis"]["drift"]
    assert odd["offset_us"] == docs["odd"]["clocks"]["davis"]["offset_us"]
    note = odd["evidence"]["session_drift"]
    assert note["used"] is False and note["left_out_sigma"]["odd"] > MAX_SESSION_SIGMA
    assert out["a"]["clocks"]["davis"]["evidence"]["session_drift"]["pooled"] == ["a", "b", "c"]
    assert out["a"]["clocks"]["davis"]["drift"] * 1e6 == pytest.approx(10.0667, abs=1e-3)


def test_two_members_that_disagree_pool_nothing() -> None:
    docs = {"a": _doc(_entry(10.0, 1.0)), "b": _doc(_entry(30.0, 1.0))}
    out = pool_session(docs, OPTS)
    for rec in docs:
        e = out[rec]["clocks"]["davis"]
        assert e["drift"] == docs[rec]["clocks"]["davis"]["drift"]
        assert e["evidence"]["session_drift"]["used"] is False
        assert "disagree" in e["evidence"]["session_drift"]["why"]


def test_a_session_of_one_and_session_drift_own_leave_the_documents_as_they_are() -> None:
    one = {"a": _doc(_entry(10.0, 1.0))}
    assert pool_session(one, OPTS) == one
    two = {"a": _doc(_entry(10.0, 1.0)), "b": _doc(_entry(11.0, 1.0))}
    assert pool_session(two, {**OPTS, "session_drift": "own"}) == two


def test_a_manual_override_is_left_as_it_is_and_pools_nothing() -> None:
    manual = _entry(99.0, 0.1)
    manual.update(override=True, offset_us=123.0)
    docs = {"a": _doc(_entry(10.0, 1.0)), "b": _doc(_entry(11.0, 1.0)), "m": _doc(manual)}
    out = pool_session(docs, OPTS)
    assert out["m"]["clocks"]["davis"] == manual
    assert out["a"]["clocks"]["davis"]["evidence"]["session_drift"]["pooled"] == ["a", "b"]


def test_the_evk4_offset_follows_the_davis_mapping_it_was_measured_against() -> None:
    # both members' EVK4 middles lie 3 s of reference time after their DAVIS middles, where
    # the DAVIS mapping's change of drift moves DAVIS events by 3e6 * change
    t_ev = 8e6
    # offsets far apart: each driver restarted, so no continuous clock
    docs = {r: _doc(_entry(d, 5.0, 1000.0 + o, 5e6), _entry(e, 1.0, 1004.0 + o, t_ev))
            for r, d, e, o in (("a", 10.0, 20.0, 0.0), ("b", 20.0, 20.0, 5e4))}
    out = pool_session(docs, {**OPTS, "drift_prior_ppm": 0.0})
    for rec, own, o in (("a", 10.0, 0.0), ("b", 20.0, 5e4)):
        old, new = docs[rec]["clocks"]["davis"], out[rec]["clocks"]["davis"]
        assert new["evidence"]["session_drift"]["continuous_clock"] == {"used": False}
        t_ref = 1004.0 + o + t_ev
        t_d = (t_ref - old["offset_us"]) / (1 + old["drift"])
        shift = new["offset_us"] + (1 + new["drift"]) * t_d - t_ref
        assert shift == pytest.approx((15.0 - own) * 1e-6 * (t_d - 5e6), abs=1e-3)
        e = out[rec]["clocks"]["evk4"]
        assert e["offset_us"] + e["drift"] * t_ev == pytest.approx(1004.0 + o + shift, abs=2e-3)
        assert e["evidence"]["session_drift"]["offset_shift_us"] == pytest.approx(shift, abs=1e-3)


def _on_line(offsets: dict, drift_ppm: float = 20.0, se: float = 30.0) -> dict:
    # middles minutes apart on one clock: offset(t) = 1000 + drift * t
    return {r: _doc(_entry(drift_ppm + dd, 5.0, 1000.0 + drift_ppm * 1e-6 * t + jump, t, se))
            for r, (t, dd, jump) in offsets.items()}


def test_middles_on_one_line_take_their_offsets_and_drift_from_it() -> None:
    docs = _on_line({"a": (1e8, 4.0, 25.0), "b": (3e8, -3.0, -20.0), "c": (5e8, 2.0, 10.0),
                     "restarted": (4e8, 0.0, 2e5)})
    out = pool_session(docs, OPTS)
    for rec in ("a", "b", "c"):
        e = out[rec]["clocks"]["davis"]
        line = e["evidence"]["session_drift"]["continuous_clock"]
        assert line["used"] and line["members"] == ["a", "b", "c"]
        assert set(line["left_out_sigma"]) == {"restarted"}
        assert e["evidence"]["drift_from"] == "session, continuous clock"
        # the line pins the drift by the middles' spread in time: 4e8 us apart, 30-us offsets
        assert e["drift"] * 1e6 == pytest.approx(20.0, abs=0.3)
        assert e["evidence"]["drift_stderr_ppm"] < 0.5
        t = e["evidence"]["t_mid_sensor_us"]
        # the offsets move onto the line, to within the jitter put on them
        assert abs(e["offset_us"] + e["drift"] * t - (1000.0 + 20e-6 * t)) < 25.0
        assert e["evidence"]["offset_stderr_us"] < 30.0
    # the restarted recording keeps its own offset, with the pooled drift
    r = out["restarted"]["clocks"]["davis"]
    assert r["evidence"]["drift_from"] == "session"
    assert r["evidence"]["session_drift"]["continuous_clock"]["used"] is False
    t = 4e8
    assert r["offset_us"] + r["drift"] * t == pytest.approx(1000.0 + 20e-6 * t + 2e5, abs=1e-2)


def test_restarted_drivers_and_session_clock_restart_keep_every_offset() -> None:
    docs = _on_line({"a": (1e8, 0.0, 0.0), "b": (3e8, 0.0, 0.0), "c": (5e8, 0.0, 0.0)})
    jumps = _on_line({"a": (1e8, 0.0, 0.0), "b": (3e8, 0.0, 7e4), "c": (5e8, 0.0, -3e5)})
    for given, opts in ((docs, {**OPTS, "session_clock": "restart"}), (jumps, OPTS)):
        out = pool_session(given, opts)
        for rec in given:
            e, own = out[rec]["clocks"]["davis"], given[rec]["clocks"]["davis"]
            assert e["evidence"]["session_drift"]["continuous_clock"] == {"used": False}
            t = own["evidence"]["t_mid_sensor_us"]
            # the mapping passes through the recording's own middle offset
            assert e["offset_us"] + e["drift"] * t == pytest.approx(
                own["evidence"]["offset_mid_us"], abs=1e-3)
            assert e["evidence"]["drift_from"] == "session"


def test_an_evk4_left_unpooled_still_follows_its_davis() -> None:
    # the DAVIS pools (10 and 20 ppm at 5 ppm each); the EVK4s disagree (20 and 60 at 1 ppm)
    docs = {r: _doc(_entry(d, 5.0, 1000.0 + o, 5e6), _entry(e, 1.0, 1004.0 + o, 8e6))
            for r, d, e, o in (("a", 10.0, 20.0, 0.0), ("b", 20.0, 60.0, 5e4))}
    out = pool_session(docs, {**OPTS, "drift_prior_ppm": 0.0})
    for rec, own in (("a", 10.0), ("b", 20.0)):
        before, after = docs[rec]["clocks"]["evk4"], out[rec]["clocks"]["evk4"]
        note = after["evidence"]["session_drift"]
        assert note["used"] is False and "disagree" in note["why"]
        assert after["drift"] == before["drift"]
        # DAVIS events at the EVK4's middle (3 s of DAVIS time after the DAVIS's) moved by
        # the DAVIS drift's change over those 3 s
        shift = (15.0 - own) * 1e-6 * 3e6
        assert after["offset_us"] - before["offset_us"] == pytest.approx(shift, abs=2e-3)
        assert note["offset_shift_us"] == pytest.approx(shift, abs=2e-3)


def test_what_was_not_pooled_says_why() -> None:
    lone = _entry(10.0, 1.0)
    manual = {**_entry(11.0, 1.0), "override": True}
    out = pool_session({"a": _doc(lone), "m": _doc(manual)}, OPTS)
    assert "fewer than two" in out["a"]["clocks"]["davis"]["evidence"]["session_drift"]["why"]
    zero = {r: _doc(_entry(10.0, 0.0)) for r in ("b", "c")}
    out = pool_session({"a": _doc(lone), **zero}, OPTS)
    assert "fewer than two" in out["a"]["clocks"]["davis"]["evidence"]["session_drift"]["why"]


@pytest.mark.parametrize("bad", [float("nan"), True, "12"])
def test_evidence_that_is_not_a_finite_number_is_a_clear_error(bad) -> None:
    broken = _entry(10.0, 1.0)
    broken["evidence"]["offset_mid_us"] = bad
    with pytest.raises(SyncInputError, match=r"recording 'b'.*offset_mid_us.*finite"):
        pool_session({"a": _doc(_entry(10.0, 1.0)), "b": _doc(broken)}, OPTS)


def test_an_evk4_on_one_clock_takes_the_line_and_its_error_at_the_ends() -> None:
    docs = {r: _doc(_entry(d, 5.0, 1000.0 + 30e-6 * t, t), _entry(e, 5.0, 400.0 + 12e-6 * t,
                                                                  t, 200.0))
            for r, t, d, e in (("a", 1e8, 30.0, 12.0), ("b", 3e8, 30.0, 12.0),
                               ("c", 5e8, 30.0, 12.0))}
    out = pool_session(docs, OPTS)
    for rec in docs:
        e = out[rec]["clocks"]["evk4"]["evidence"]
        assert e["drift_from"] == "session, continuous clock"
        assert e["drift_ppm"] == pytest.approx(12.0, abs=0.01)
        # the error at the ends: the line's at the middle widened by the drift's over half
        # the span, and no larger than the recording's own
        assert e["offset_stderr_us"] < e["error_anywhere_stderr_us"] < 200.0


def test_the_cli_refuses_a_recording_given_twice(tmp_path) -> None:
    p = tmp_path / "a.json"
    p.write_text(dumps_json(_doc(_entry(10.0, 1.0))))
    run = subprocess.run([sys.executable, "-m", "mmid.cli", "sync-session", "a",
                          str(tmp_path / "out.json"), f"a={p}", f"a={p}"],
                         capture_output=True, text=True)
    assert run.returncode != 0 and "more than once" in run.stderr
    assert not (tmp_path / "out.json").exists()


def test_evidence_without_what_is_pooled_is_a_clear_error_naming_the_file(tmp_path) -> None:
    old = _entry(10.0, 1.0)
    del old["evidence"]["half_span_us"]
    paths = {}
    for rec, doc in (("a", _doc(_entry(10.0, 1.0))), ("old", _doc(old))):
        paths[rec] = tmp_path / rec / "sync_measured.json"
        paths[rec].parent.mkdir()
        paths[rec].write_text(dumps_json(doc))
    out = tmp_path / "a" / "sync.json"
    with pytest.raises(SyncInputError, match=r"old/sync_measured.json: clocks.davis.*half_span"):
        run_session_sync("a", paths, out, OPTS)
    assert not out.exists()
    with pytest.raises(SyncInputError, match="not among"):
        run_session_sync("z", paths, out, OPTS)


def test_a_session_of_one_is_written_with_the_same_bytes(tmp_path) -> None:
    measured = tmp_path / "sync_measured.json"
    measured.write_text(dumps_json(_doc(_entry(10.0, 1.0), _entry(-3.0, 2.0))))
    run_session_sync("a", {"a": measured}, tmp_path / "sync.json", OPTS)
    assert (tmp_path / "sync.json").read_bytes() == measured.read_bytes()


def test_the_cli_writes_the_same_as_the_library(tmp_path) -> None:
    paths = {}
    for rec, d in (("a", 10.0), ("b", 12.0), ("c", 11.0)):
        paths[rec] = tmp_path / f"{rec}.json"
        paths[rec].write_text(dumps_json(_doc(_entry(d, 1.0))))
    run_session_sync("b", paths, tmp_path / "lib.json", OPTS)
    subprocess.run([sys.executable, "-m", "mmid.cli", "sync-session", "b",
                    str(tmp_path / "cli.json"), *(f"{r}={p}" for r, p in paths.items())],
                   check=True)
    assert (tmp_path / "cli.json").read_bytes() == (tmp_path / "lib.json").read_bytes()


# --- against truth: synthetic sessions (IMU streams of mmid.synth, no rendering) ---------------

def _synth_sessions(clock: str) -> list[dict]:
    from mmid.rig import load_rig

    rig = load_rig(Path(__file__).resolve().parents[2] / "calibration" / "rig.yaml")
    out = []
    for s in range(2):
        docs, truth = {}, {}
        for k in range(4):
            rec = f"s{s}_{k}"
            imus, clocks, span = synth_imus({"id": rec, "seed": 40 + 10 * s + k,
                                             "duration_s": 5.0, "rig_session": f"S{s}",
                                             "clocks": {"session_clock": clock}}, rig)
            # the windows alone, so the drift is what a recording pins poorly
            res = synchronize(*synth_imu_pair(imus, False), None, None,
                              {**OPTS, "record_time_drift": False})
            assert not res.failures
            docs[rec], truth[rec] = res.doc, (clocks["davis"], span)
        out.append({"own": docs, "pooled": pool_session(docs, OPTS), "truth": truth})
    return out


@pytest.fixture(scope="module")
def sessions() -> list[dict]:
    return _synth_sessions("restart")


@pytest.fixture(scope="module")
def continuous() -> list[dict]:
    return _synth_sessions("continuous")


def test_a_sessions_recordings_share_their_drift_not_their_offsets(sessions) -> None:
    for s in sessions:
        drifts = [c.drift * 1e6 for c, _ in s["truth"].values()]
        offsets = [c.offset_us for c, _ in s["truth"].values()]
        assert np.ptp(drifts) < 2.0  # the wander, 0.2 ppm
        assert np.ptp(offsets) > 1000.0
    assert abs(sessions[0]["truth"]["s0_0"][0].drift - sessions[1]["truth"]["s1_0"][0].drift) \
        > 2e-6


def test_the_pooled_drift_is_closer_to_truth_than_the_recordings_own(sessions) -> None:
    own, pooled, stated = [], [], []
    for s in sessions:
        for rec, (clock, span) in s["truth"].items():
            own.append(errors_us(s["own"][rec]["clocks"]["davis"], clock, span)["drift_ppm"])
            e = s["pooled"][rec]["clocks"]["davis"]
            assert e["evidence"]["session_drift"]["used"]
            # restarted drivers: offsets of their own, never one line
            assert e["evidence"]["session_drift"]["continuous_clock"]["used"] is False
            pooled.append(errors_us(e, clock, span)["drift_ppm"])
            stated.append(e["evidence"]["drift_stderr_ppm"])
    own, pooled = np.array(own), np.array(pooled)
    assert np.sqrt(np.mean(pooled ** 2)) < 0.6 * np.sqrt(np.mean(own ** 2))
    # and the pooled error is within what it states (4 sigma, the windows' optimism)
    assert np.all(np.abs(pooled) < 4.0 * np.array(stated))



def test_a_continuous_sessions_clock_is_closer_to_truth_everywhere(continuous) -> None:
    own, pooled = [], []
    for s in continuous:
        starts = [span[0] for _, span in s["truth"].values()]
        assert np.ptp(starts) > 60e6  # the recordings lie minutes apart in the session
        assert len({(c.offset_us, c.drift) for c, _ in s["truth"].values()}) == 1
        for rec, (clock, span) in s["truth"].items():
            e = s["pooled"][rec]["clocks"]["davis"]
            assert e["evidence"]["session_drift"]["continuous_clock"]["used"]
            own.append(errors_us(s["own"][rec]["clocks"]["davis"], clock, span)["anywhere"])
            b = errors_us(e, clock, span)
            pooled.append(b["anywhere"])
            assert abs(b["drift_ppm"]) < 1.0
    own, pooled = np.array(own), np.array(pooled)
    assert np.sqrt(np.mean(pooled ** 2)) < 0.6 * np.sqrt(np.mean(own ** 2))
