"""The four real recordings in ../shared/data/real/ (made by real drivers), read-only."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.ingest_bags import REAL, evt3_reference
from rosbags.highlevel import AnyReader

from mmid.cli import main
from mmid.formats.frame_rows import read_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.rosmsgs import typestore
from mmid.ingest import inspect_bag, run_ingest
from mmid.ingest.decoders import parse_packet

pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason="real recordings not present")

EVT3_DB3 = REAL / "evt3_trigger_db3"
MONO_DB3 = REAL / "mono_db3"
EVT3_BAG = REAL / "evt3_ros1_bag" / "test_events_1.bag"
RS_BAG = REAL / "realsense_sdk_bag" / "single_depth_color_640x480.bag"


def _events(out, cam="evk4", suffix=""):
    return pq.read_table(out / "events" / f"{cam}{suffix}.parquet").to_pydict()


def test_evt3_db3_matches_the_driver_codec_checksums(tmp_path):
    # event_camera_codecs' own test of this recording sums t (ns), x, y, p of every event
    out = tmp_path / "ingest"
    report = run_ingest(EVT3_DB3, out, {"evt3_time_anchor": "sensor"})
    ev, tr = _events(out), _events(out, suffix="_trigger")
    assert len(ev["t"]) == 82469
    assert (sum(ev["t"]) * 1000, sum(ev["x"]), sum(ev["y"]), sum(ev["p"])) == \
        (1222326831810000, 42078718, 31656267, 41439)
    assert (sum(tr["t"]) * 1000, sum(tr["p"]), sum(tr["id"])) == (29096982000, 1, 0)
    assert report["repairs"] == []
    meta = json.loads((out / "events" / "evk4.json").read_text())
    assert (meta["width"], meta["height"], meta["count"]) == (1280, 720, 82469)


def test_mono_db3_matches_the_driver_codec_checksums(tmp_path):
    out = tmp_path / "ingest"
    run_ingest(MONO_DB3, out, {})
    ev = _events(out)
    assert (sum(ev["t"]) * 1000, sum(ev["x"]), sum(ev["y"]), sum(ev["p"])) == \
        (4950000, 34450, 26450, 50)


@pytest.mark.parametrize("bag", [EVT3_BAG, EVT3_DB3], ids=["ros1", "db3"])
def test_evt3_matches_the_slow_reference_decoder(tmp_path, bag):
    out = tmp_path / "ingest"
    report = run_ingest(bag, out, {})
    ros2 = bag.suffix != ".bag"
    ref_cd, ref_tr, state, stamps = [], [], None, []
    with AnyReader([bag], default_typestore=typestore(ros2)) as r:
        for _, _, raw in r.messages():
            h = parse_packet(raw, ros2)
            words = np.frombuffer(bytes(raw[h.offset:h.offset + h.size]), "<u2")
            cd, tr, state = evt3_reference(words, state)
            t = [c[0] for c in cd]
            assert t == sorted(t), "times go back within a packet"
            assert all(0 <= c[1] < h.width and 0 <= c[2] < h.height for c in cd)
            ref_cd += cd
            ref_tr += tr
            stamps.append(h.stamp_us)
    anchor = report["streams"]["events"]["evk4"]["evt3"]["anchor_us"]
    assert anchor % (1 << 24) == 0
    ev, tr = _events(out), _events(out, suffix="_trigger")
    order = sorted(range(len(ref_cd)), key=lambda i: ref_cd[i][0])  # stable, as ingest sorts
    assert ev["t"] == [ref_cd[i][0] + anchor for i in order]
    assert ev["x"] == [ref_cd[i][1] for i in order]
    assert ev["y"] == [ref_cd[i][2] for i in order]
    assert ev["p"] == [ref_cd[i][3] for i in order]
    assert tr["t"] == sorted(t + anchor for t, _, _ in ref_tr)
    # header anchor: event times read in the header stamps' clock (within one wrap)
    assert abs(ev["t"][0] - stamps[0]) < (1 << 23)
    index = np.load(out / "events" / "evk4.index.npy")
    t0 = ev["t"][0]
    assert report["streams"]["events"]["evk4"]["t0_us"] == t0
    k = len(index) // 2
    assert ev["t"][index[k]] >= t0 + k * 1000 > ev["t"][index[k] - 1]


def test_realsense_sdk_bag_reads_its_device_topics(tmp_path):
    out = tmp_path / "ingest"
    report = run_ingest(RS_BAG, out, {"required_streams": ["d435i_depth", "d435i_color"]})
    assert report["realsense_sdk_bag"] is True
    depth = read_frames(IngestLayout(out), "d435i_depth")
    rgb = read_frames(IngestLayout(out), "d435i_color")
    assert depth.shape == (2, 480, 640) and depth.dtype == np.uint16 and depth.max() > 0
    assert rgb.shape == (1, 480, 640, 3) and rgb.dtype == np.uint8
    table = pq.read_table(out / "frames" / "d435i_depth.parquet").to_pydict()
    assert table["index"] == [0, 1] and table["t"] == [360815089, 360981765]
    info = json.loads((out / "camera_info" / "d435i_depth.json").read_text())
    assert info["depth_scale_m"] == pytest.approx(0.001) and info["width"] == 640
    assert info["K"][0][0] == pytest.approx(390.43145752)


def test_inspect_and_ingest_commands_on_real_bags(tmp_path, capsys):
    assert main(["inspect", str(EVT3_BAG)]) == 0
    text = capsys.readouterr().out
    assert "/event_camera/events" in text and "events:evk4" in text and "517" in text
    summary = inspect_bag(RS_BAG, {})
    assert summary["topics"]["/device_0/sensor_0/Depth_0/image/data"]["stream"] == "d435i_depth"
    out = tmp_path / "cli"
    assert main(["ingest", str(MONO_DB3), str(out), "--qa", str(tmp_path / "rate.png")]) == 0
    assert (out / "report.json").is_file() and (tmp_path / "rate.png").stat().st_size > 0
    # a stream that is not there: a clear error, nothing written
    assert main(["ingest", str(MONO_DB3), str(tmp_path / "x"), "--require", "d435i_depth"]) == 1
    assert "required stream 'd435i_depth' missing" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
