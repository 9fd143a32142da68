"""Stream faults, fed by mmid.synth's recorder faults: each counted and named per topic in the
report by its policy, or the ingest refused naming topic and message; camera_info against the
rig."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from mmid.errors import BagError
from mmid.formats.frame_rows import read_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.ingest import run_ingest
from mmid.ingest.faults import clock_jumps, stamp_faults
from mmid.rig import load_rig
from mmid.synth import make_arrays
from mmid.synth.spec import resolve_recorder
from mmid.synth.writer import write_bag

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "calibration" / "rig.yaml"
SPEC = {"id": "flt", "seed": 8, "duration_s": 0.3, "bag_format": "ros1",
        "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05}}
COLOR = {"rgb8": "/camera/color/image_raw", "jpeg": "/camera/color/image_raw/compressed",
         "png": "/camera/color/image_raw/compressed"}


@pytest.fixture(scope="module")
def rec():
    return make_arrays(SPEC, load_rig(RIG))


def _bag(rec, tmp, recorder):
    spec = dict(rec.spec, recorder=resolve_recorder(recorder, "test"))
    bag, _ = write_bag(dataclasses.replace(rec, spec=spec), tmp / recorder.replace(";", "_"))
    return bag


def _repair(report, kind):
    (r,) = [r for r in report["repairs"] if r["kind"] == kind]
    return r


def _frames(out):
    return read_frames(IngestLayout(out), "d435i_color")


@pytest.fixture(scope="module")
def twins(rec, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("twins")
    out = {}
    for color in COLOR:
        run_ingest(_bag(rec, tmp, f"color={color}"), tmp / f"out_{color}", {})
        out[color] = _frames(tmp / f"out_{color}")
    return out


def test_dropped_frames_are_a_gap_counted_on_their_topic(rec, tmp_path):
    bag = _bag(rec, tmp_path, "drop_frames=2")
    report = run_ingest(bag, tmp_path / "out", {})
    f = report["topics"][COLOR["rgb8"]]["faults"]
    assert (f["gaps"], f["missing"]) == (1, 2) and f["longest_gap_us"] > 2.5 * f["period_us"]
    rep = _repair(report, "stream_gaps")
    assert rep["policy"] == "warn" and f"topic {COLOR['rgb8']}: message 4 " in rep["first_position"]
    assert report["topics"]["/camera/depth/image_rect_raw"]["faults"]["gaps"] == 0
    with pytest.raises(BagError, match=rf"topic {COLOR['rgb8']}: message 4 .*1 gaps longer "
                                       r"than 2.5 periods .*2 samples missing"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"stream_gaps": "error"}})


def test_a_frame_repeating_a_stamp_is_dropped(rec, twins, tmp_path):
    bag = _bag(rec, tmp_path, "duplicate_stamps=1")
    report = run_ingest(bag, tmp_path / "out", {})
    n = len(rec.frames["d435i_color"].t)
    i = n // 2 + 2
    assert np.array_equal(_frames(tmp_path / "out"), np.delete(twins["rgb8"], i, axis=0))
    rep = _repair(report, "duplicate_stamps")
    assert rep["count"] == 1 and f"message {i} " in rep["first_position"]
    assert report["topics"][COLOR["rgb8"]]["faults"]["duplicate_stamps"] == 1
    with pytest.raises(BagError, match=rf"message {i} .*header stamp \d+ µs repeats"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"duplicate_stamps": "error"}})


@pytest.mark.parametrize("color", ["rgb8", "jpeg", "png"])
def test_an_undecodable_frame_is_skipped_never_released(rec, twins, tmp_path, color):
    bag = _bag(rec, tmp_path, f"color={color};corrupt_frames=1")
    report = run_ingest(bag, tmp_path / "out", {})
    i = len(rec.frames["d435i_color"].t) // 4
    got = _frames(tmp_path / "out")
    assert np.array_equal(got, np.delete(twins[color], i, axis=0))
    rep = _repair(report, "undecodable_messages")
    assert rep["policy"] == "skip" and f"topic {COLOR[color]}: message {i} " in \
        rep["first_position"]
    assert report["streams"]["frames"]["d435i_color"]["count"] == len(got)
    why = "cut short" if color != "rgb8" else "cannot hold"
    with pytest.raises(BagError, match=rf"message {i} .*cannot read the image: .*{why}"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"undecodable": "error"}})
    assert not (tmp_path / "out2").exists()


def test_a_stamp_far_from_its_record_time(rec, tmp_path):
    bag = _bag(rec, tmp_path, "late_imu_us=1500000")
    report = run_ingest(bag, tmp_path / "out", {})
    f = report["topics"]["/camera/imu"]["faults"]
    assert f["record_outliers"] > 0 and f["max_record_deviation_us"] > 1_000_000
    assert f["clock_jumps"] == 0  # a stalled recorder is no clock jump
    assert _repair(report, "record_outliers")["policy"] == "warn"
    with pytest.raises(BagError, match=r"topic /camera/imu: message \d+ .*header stamps further "
                                       r"than 1000000 µs from their record time"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"record_outliers": "error"}})


def test_a_clock_jump_refuses_the_recording_by_default(rec, tmp_path):
    bag = _bag(rec, tmp_path, "clock_jump_us=400000")
    n = len(rec.imu["davis_imu"].t)
    with pytest.raises(BagError, match=rf"topic /dvs/imu: message {n // 2} .*the sensor's clock "
                                       r"jumps by 400000 µs against the record time"):
        run_ingest(bag, tmp_path / "out", {})
    report = run_ingest(bag, tmp_path / "out", {"policies": {"clock_jumps": "warn"}})
    f = report["topics"]["/dvs/imu"]["faults"]
    assert f["jumps"] == [{"at": n // 2, "size_us": 400000}]
    assert _repair(report, "clock_jumps")["count"] == 1


def test_fault_checks_on_their_own():
    t = np.arange(0, 20_000, 1000)  # 1 kHz
    r = t + 5000
    f = stamp_faults(t, r, 2.5, 1_000_000, 100_000)
    assert (f["gaps"], f["duplicate_stamps"], f["backwards"], f["clock_jumps"],
            f["record_outliers"]) == (0, 0, 0, 0, 0)
    t2 = np.concatenate([t[:5], t[8:]])  # three lost
    f = stamp_faults(t2, t2 + 5000, 2.5, 1_000_000, 100_000)
    assert (f["gaps"], f["missing"], f["first_gap"]) == (1, 3, 5)
    t3 = t.copy()
    t3[7] = t3[6]
    t3[12] = 3000
    f = stamp_faults(t3, r, 2.5, 1_000_000, 100_000)
    assert (f["duplicate_stamps"], f["first_duplicate_stamp"], f["backwards"]) == (2, 7, 1)
    jumped = np.where(np.arange(40) >= 20, 10_000_000, 0) + np.arange(40) * 1000
    assert clock_jumps(jumped, np.arange(40) * 1000, 100_000) == [(20, 10_000_000)]
    assert clock_jumps(np.arange(40) * 1000, jumped, 100_000) == []  # the recorder's clock
    stalled = np.maximum.accumulate(np.where(np.arange(40) == 20, 300_000, 0)
                                    + np.arange(40) * 1000)
    assert clock_jumps(np.arange(40) * 1000, stalled, 100_000) == []


def test_camera_info_against_the_rig(rec, tmp_path):
    bag = _bag(rec, tmp_path, "color=rgb8")
    report = run_ingest(bag, tmp_path / "out", {}, rig=RIG)
    check = report["camera_info_check"]
    assert check["result"] == "every camera_info agrees with the rig" and check["policy"] == "warn"
    assert set(check["streams"]) == {"d435i_color", "d435i_depth", "davis"}
    assert check["streams"]["d435i_color"]["scale"] == pytest.approx(0.05)
    doc = yaml.safe_load(RIG.read_text())
    doc["sensors"]["davis"]["K"][0][0] *= 1.1  # the rig's DAVIS focal length 10 % longer
    doc["sensors"]["d435i_depth"]["width"] = 1000  # and a depth resolution of another shape
    other = tmp_path / "rig.yaml"
    other.write_text(yaml.safe_dump(doc))
    report = run_ingest(bag, tmp_path / "out2", {}, rig=other)
    check = report["camera_info_check"]
    assert check["result"] == "2 camera_info disagree with the rig (warn)"
    assert "focal length" in check["streams"]["davis"]["mismatches"][0]
    assert "not the rig's 1000x720" in check["streams"]["d435i_depth"]["mismatches"][0]
    assert {r["stream"] for r in report["repairs"] if r["kind"] == "camera_info_mismatch"} == \
        {"davis", "d435i_depth"}
    with pytest.raises(BagError, match=r"topic /camera/depth/camera_info: camera_info disagrees "
                                       r"with .*rig\.yaml \(d435i_depth\): resolution 64x36"):
        run_ingest(bag, tmp_path / "out3", {"policies": {"camera_info_mismatch": "error"}},
                   rig=other)
    assert run_ingest(bag, tmp_path / "out4", {})["camera_info_check"]["result"] == \
        "not checked: no rig given"


@pytest.mark.parametrize("recorder, policy", [
    ("drop_frames=2", "stream_gaps"), ("duplicate_stamps=1", "duplicate_stamps"),
    ("corrupt_frames=1", "undecodable"), ("late_imu_us=1500000", "record_outliers"),
    ("clock_jump_us=400000", None)])
def test_a_refused_recording_leaves_nothing_half_written(rec, tmp_path, recorder, policy):
    bag = _bag(rec, tmp_path, recorder)
    out = tmp_path / "out"
    lenient = {"policies": {"clock_jumps": "warn"}}
    run_ingest(bag, out, lenient)  # a good earlier run's output is in place
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    beside = sorted(p.name for p in tmp_path.iterdir())
    strict = {"policies": {policy: "error"}} if policy else {}
    with pytest.raises(BagError):
        run_ingest(bag, out, strict)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before  # the earlier output untouched, nothing of the failed run in it
    assert sorted(p.name for p in tmp_path.iterdir()) == beside  # no temporary left beside
    with pytest.raises(BagError):
        run_ingest(bag, tmp_path / "fresh", strict)
    assert not (tmp_path / "fresh").exists()


def test_stamp_log_keeps_eight_bytes_a_column_and_gives_the_columns_back():
    import sys

    from mmid.ingest.faults import StampLog

    log = StampLog()
    assert log.columns().shape == (3, 0)
    n = 100_000
    for i in range(n):
        log.add(1_000 * i, 1_000 * i + 7, i)
    cols = log.columns()
    assert cols.dtype == np.int64 and cols.shape == (3, n)
    assert cols[0, -1] == 1_000 * (n - 1) and cols[1, 5] == 5_007 and cols[2, 9] == 9
    assert len(log) == n and log.index[42] == 42 and log.rec[42] == 42_007
    # what a list of tuples took: some 90 bytes a message; the log about 24
    held = sum(sys.getsizeof(c) for c in (log.t, log.rec, log.index))
    assert held < 32 * n
