"""run_ingest end to end on tiny bags in each container format (ROS 1, mcap, sqlite3)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.ingest_bags import T0, event_array, image, packet, rig_bag, store, write_bag

from mmid.errors import BagError, ConfigError
from mmid.formats.frame_rows import read_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.release_layout import RECORDED_FRAME_SCHEMA
from mmid.ingest import run_ingest

REQUIRED = ["davis", "evk4", "d435i_color", "d435i_depth", "d435i_imu", "davis_imu"]


def _table(out, rel):
    return pq.read_table(out / rel).to_pydict()


@pytest.mark.parametrize("fmt", ["ros1", "mcap", "db3"])
def test_ingest_writes_the_contract_layout(tmp_path, fmt):
    bag, truth = rig_bag(tmp_path / ("rig.bag" if fmt == "ros1" else "rig"), fmt)
    out = tmp_path / "work" / "ingest"
    opts = {"required_streams": REQUIRED, "row_group_rows": 2048, "decode_batch_events": 1000,
            "index_step_us": 1000}
    report = run_ingest(bag, out, opts)
    for cam in ("davis", "evk4"):
        ev = _table(out, f"events/{cam}.parquet")
        t, x, y, p = (np.concatenate(c) for c in zip(*truth[cam], strict=True))
        order = np.argsort(t, kind="stable")
        assert ev["t"] == t[order].tolist() and ev["x"] == x[order].tolist()
        assert ev["y"] == y[order].tolist() and ev["p"] == p[order].tolist()
        meta = json.loads((out / "events" / f"{cam}.json").read_text())
        assert meta["count"] == len(t) and meta["t0_us"] == int(t.min())
        assert meta["t1_us"] == int(t.max())
        index = np.load(out / "events" / f"{cam}.index.npy")
        tt = np.asarray(ev["t"])
        bounds = meta["t0_us"] + np.arange(len(index)) * meta["index_step_us"]
        assert index.tolist() == np.searchsorted(tt, bounds, side="left").tolist()
        assert index[-1] == len(tt)
        md = pq.ParquetFile(out / "events" / f"{cam}.parquet").metadata
        assert md.row_group(0).column(0).compression == "ZSTD"
        assert md.row_group(0).num_rows == min(2048, len(tt))
    assert report["streams"]["events"]["davis"]["reordered"] > 0  # overlapping messages sorted
    assert report["repairs"] == []
    rgb = read_frames(IngestLayout(out), "d435i_color")
    assert np.array_equal(rgb, np.stack(truth["rgb"]))  # bgr8 came back as RGB
    assert np.array_equal(read_frames(IngestLayout(out), "d435i_depth"), np.stack(truth["depth"]))
    assert read_frames(IngestLayout(out), "davis").shape == (6, 26, 34)
    ft = _table(out, "frames/d435i_depth.parquet")
    assert ft["index"] == list(range(6)) and ft["t"] == [T0 + 33_333 * k for k in range(6)]
    assert ft["t_record"] == [T0 + 33_333 * k + 5000 for k in range(6)]
    im = _table(out, "imu/d435i_imu.parquet")
    assert im["t"] == [T0 + 2000 * k for k in range(100)]
    assert im["t_record"][0] == T0 + 200 and im["gy"][3] == pytest.approx(0.06)
    assert im["az"][0] == pytest.approx(9.81)
    assert len(_table(out, "imu/davis_imu.parquet")["t"]) == 100
    info = json.loads((out / "camera_info" / "d435i_depth.json").read_text())
    assert info["depth_scale_m"] == 0.001 and info["K"][0][0] == 300.0
    assert json.loads((out / "report.json").read_text()) == report


def test_same_inputs_give_the_same_bytes(tmp_path):
    bag, _ = rig_bag(tmp_path / "rig.bag", "ros1")
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        run_ingest(bag, out, {"row_group_rows": 2048})
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*") if p.is_file())
    assert len(files) >= 15
    for rel in files:
        assert (outs[0] / rel).read_bytes() == (outs[1] / rel).read_bytes(), rel


def test_split_imu_topics_are_merged_onto_gyro_times(tmp_path):
    bag, _ = rig_bag(tmp_path / "rig.bag", "ros1", split_imu=True)
    out = tmp_path / "ingest"
    report = run_ingest(bag, out, {})
    im = _table(out, "imu/d435i_imu.parquet")
    # gyro at stamp + 1 ms; accel every 4 ms with ax = 0.001 * t: interpolation is exact
    assert im["t"][0] == T0 + 1000
    assert np.allclose(im["ax"], 0.001 * np.asarray(im["t"], dtype=float))
    assert im["gy"][1] == pytest.approx(0.02)
    # the last gyro samples are later than the last accel sample: dropped and counted
    (rep,) = [r for r in report["repairs"] if r["kind"] == "imu_merge_outside_accel"]
    assert rep["count"] == len(range(100)) - len(im["t"]) == 2


def test_directory_with_one_bag_and_failure_leaves_nothing(tmp_path):
    d = tmp_path / "bagdir"
    d.mkdir()
    rig_bag(d / "recording.bag", "ros1")
    out = tmp_path / "ingest"
    run_ingest(d, out, {})
    assert (out / "events" / "davis.parquet").is_file()
    # a failed run (required stream absent) keeps the old output and leaves no temporary
    with pytest.raises(BagError, match="required stream 'gps' missing"):
        run_ingest(d, out, {"required_streams": ["gps"]})
    assert (out / "report.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bagdir", "ingest"]


def test_evt3_from_the_synth_writer_comes_back_in_the_evk4_clock(tmp_path):
    # the synthetic writer's own encoder: counter = EVK4 µs mod 2^24, header = first event time
    from mmid.synth import messages as synth_msgs

    rng = np.random.default_rng(5)
    t = np.sort(rng.integers(99_000_000, 99_000_000 + 40_000, 4000))  # past several wraps
    x, y, p = rng.integers(0, 1280, 4000), rng.integers(0, 720, 4000), rng.integers(0, 2, 4000)
    msgs = []
    for k, sl in enumerate(np.array_split(np.arange(4000), 40)):
        payload = synth_msgs.evt3_encode(t[sl], x[sl], y[sl], p[sl])
        raw = synth_msgs.event_packet(True, int(t[sl][0]), "evk4", k, 720, 1280, payload)
        msgs.append(("/event_camera/events", "event_camera_msgs/msg/EventPacket", k + 1, raw))
    bag = write_bag(tmp_path / "syn", "db3", msgs)
    run_ingest(bag, tmp_path / "out", {})
    ev = _table(tmp_path / "out", "events/evk4.parquet")
    order = np.argsort(t, kind="stable")
    assert ev["t"] == t[order].tolist() and ev["x"] == x[order].tolist()


def test_mcap_reader_reads_what_rosbags_reads(tmp_path):
    from rosbags.highlevel import AnyReader

    from mmid.formats.rosmsgs import typestore
    from mmid.ingest.bagio import open_bag

    bag, _ = rig_bag(tmp_path / "rig", "mcap")
    with open_bag(bag) as b, AnyReader([bag], default_typestore=typestore(True)) as r:
        topics = set(b.topics)
        fast = [(t, ts, bytes(raw)) for t, ts, raw in b.messages(topics)]
        generic = [(c.topic, ts, bytes(raw)) for c, ts, raw in r.messages()]
    assert b.recording.storage == "mcap" and len(fast) == len(generic) == 260
    assert sorted(fast) == sorted(generic)


def test_unclaimed_event_topics_get_streams_named_after_them_and_overrides_merge(tmp_path):
    ts = store(False)
    t = np.arange(10, 20)
    msg = event_array(ts, "dvs_msgs", t, t, t, t % 2)
    bag = write_bag(tmp_path / "a.bag", "ros1", [("/left/events", "dvs_msgs/msg/EventArray", 1, msg),
                                                 ("/dvs/events", "dvs_msgs/msg/EventArray", 2, msg)])
    report = run_ingest(bag, tmp_path / "out", {})
    assert report["plan"]["events"] == {"davis": "/dvs/events", "left_events": "/left/events"}
    assert (tmp_path / "out" / "events" / "left_events.parquet").is_file()
    # an override names only what differs: /left/events becomes the DAVIS, defaults stay
    report = run_ingest(bag, tmp_path / "out2", {"topics": {"events": {"davis": ["/left/events"]}}})
    assert report["plan"]["events"] == {"davis": "/left/events", "dvs_events": "/dvs/events"}
    assert report["plan"]["auto_events"] == ["dvs_events"]


def test_compressed_images(tmp_path):
    import cv2

    ts = store(False)
    CI = ts.types["sensor_msgs/msg/CompressedImage"]
    rgb = np.random.default_rng(6).integers(0, 256, (8, 10, 3), dtype=np.uint8)
    depth = np.arange(80, dtype=np.uint16).reshape(8, 10) * 300
    png = cv2.imencode(".png", rgb[:, :, ::-1])[1].ravel()  # OpenCV encodes BGR
    dpng = np.concatenate([np.zeros(12, np.uint8), cv2.imencode(".png", depth)[1].ravel()])
    from helpers.ingest_bags import header

    msgs = [("/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage", 1,
             CI(header=header(ts, 5), format="rgb8; png compressed bgr8", data=png)),
            ("/camera/depth/image_rect_raw/compressedDepth", "sensor_msgs/msg/CompressedImage", 2,
             CI(header=header(ts, 5), format="16UC1; compressedDepth png", data=dpng))]
    report = run_ingest(write_bag(tmp_path / "c.bag", "ros1", msgs), tmp_path / "out", {})
    assert np.array_equal(read_frames(IngestLayout(tmp_path / "out"), "d435i_color")[0], rgb)
    assert np.array_equal(read_frames(IngestLayout(tmp_path / "out"), "d435i_depth")[0], depth)
    # and each message as recorded, its bytes untouched, beside the decoded stack
    for stream, fmt, data in (("d435i_color", "rgb8; png compressed bgr8", png),
                              ("d435i_depth", "16UC1; compressedDepth png", dpng)):
        t = pq.read_table(tmp_path / "out" / "frames" / "recorded" / f"{stream}.parquet")
        assert t.schema == RECORDED_FRAME_SCHEMA
        assert t.to_pydict() == {"index": [0], "format": [fmt], "data": [data.tobytes()]}
        assert report["streams"]["frames"][stream]["recorded"] == {"count": 1, "formats": [fmt]}
    assert not (tmp_path / "out" / "frames" / "recorded" / "davis.parquet").exists()


def test_libcaer_cmp_packets_through_a_bag(tmp_path):
    ts = store(True)
    # one packet: ADDR_X 7, TIME_HIGH 1, TIME_LOW 5, ADDR_Y 3 (ON), VECT_BASE_Y 10 OFF, VECT_8 0b101
    words = np.array([0x2000 | 7, 0x0000 | 1, 0x1000 | 5, 0x3000 | 0x800 | 3, 0x4000 | 10,
                      0x5000 | 0b101], dtype="<u2")
    msg = packet(ts, words.tobytes(), "libcaer_cmp", 0, width=346, height=260,
                 time_base=2_000_000_000)
    bag = write_bag(tmp_path / "c", "db3", [("/dvs/events", "event_camera_msgs/msg/EventPacket",
                                             1, msg)])
    report = run_ingest(bag, tmp_path / "out", {})
    ev = _table(tmp_path / "out", "events/davis.parquet")
    t = 2_000_000 + (1 << 12) + 5
    assert ev == {"t": [t, t, t], "x": [7, 7, 7], "y": [3, 10, 12], "p": [1, 0, 0]}
    assert report["streams"]["events"]["davis"]["encoding"] == "libcaer_cmp"


def test_frame_size_change_is_refused(tmp_path):
    ts = store(False)
    msgs = [("/dvs/image_raw", "sensor_msgs/msg/Image", k + 1,
             image(ts, np.zeros((4, 4 + k), np.uint8), "mono8", k)) for k in range(2)]
    with pytest.raises(BagError, match=r"topic /dvs/image_raw: message 1 .*differs from the first"):
        run_ingest(write_bag(tmp_path / "f.bag", "ros1", msgs), tmp_path / "out", {})


def test_inspect_reports_span_rates_and_plan(tmp_path):
    from mmid.ingest import inspect_bag
    from mmid.ingest.report import format_inspect

    bag, _ = rig_bag(tmp_path / "rig.bag", "ros1", split_imu=True)
    s = inspect_bag(bag)
    assert s["topics"]["/dvs/events"] | {"rate_hz": None} == {
        "type": "dvs_msgs/msg/EventArray", "messages": 20, "kind": "events", "stream": "davis",
        "rate_hz": None, "definition": "known",
        "layout": "event array (x, y, ts, polarity per event)"}
    assert s["topics"]["/camera/gyro/sample"]["role"] == "gyro"
    assert 90 < s["topics"]["/dvs/events"]["rate_hz"] < 110 and s["span"]["duration_s"] > 0.19
    text = format_inspect(s)
    assert "imu_split:d435i_imu (accel)" in text and "frames:d435i_depth" in text


@pytest.mark.parametrize("compression", [None, "lz4", "bz2"])
def test_ros1_fast_path_reads_what_rosbags_reads(tmp_path, compression):
    from rosbags.highlevel import AnyReader

    from mmid.formats.rosmsgs import typestore
    from mmid.ingest.bagio import open_bag

    bag, _ = rig_bag(tmp_path / "rig.bag", "ros1", split_imu=True, compression=compression)
    with open_bag(bag) as b, AnyReader([bag], default_typestore=typestore(False)) as r:
        topics = set(b.topics)
        fast = [(t, ts, bytes(raw)) for t, ts, raw in b.messages(topics)]
        conns = [c for c in r.connections if c.topic in topics]  # rosbags' own reader
        generic = [(c.topic, ts, bytes(raw)) for c, ts, raw in r.messages(connections=conns)]
    assert len(fast) == len(generic) > 300
    assert fast == generic  # the same order too
    assert [m[1] for m in fast] == sorted(m[1] for m in fast)  # record-time order


@pytest.mark.parametrize("encoding,size,want", [("libcaer_cmp", (346, 260), "davis"),
                                                ("mono", (346, 260), "davis"),
                                                ("evt3", (1280, 720), "evk4")])
def test_shared_event_camera_topic_is_named_by_encoding_and_sensor_size(tmp_path, encoding,
                                                                         size, want):
    # libcaer_driver (DAVIS) and metavision_driver (EVK4) both publish /event_camera/events
    ts = store(True)
    payload = {"libcaer_cmp": np.array([0x0000, 0x1000 | 5, 0x2000 | 7, 0x3000 | 3], "<u2"),
               "mono": np.array([(7 << 32) | (3 << 48) | (1 << 63)], "<u8"),
               "evt3": np.array([0x8000 | 1, 0x6000 | 5, 0x0000 | 3, 0x2000 | 7], "<u2")}
    msg = packet(ts, payload[encoding].tobytes(), encoding, 0, width=size[0], height=size[1],
                 time_base=2_000_000_000)
    bag = write_bag(tmp_path / "c", "db3", [("/event_camera/events",
                                             "event_camera_msgs/msg/EventPacket", 1, msg)])
    report = run_ingest(bag, tmp_path / "out", {})
    assert list(report["streams"]["events"]) == [want]
    ev = _table(tmp_path / "out", f"events/{want}.parquet")
    assert (ev["x"], ev["y"]) == ([7], [3])


def test_zstd_level_is_configurable_and_changes_only_the_bytes(tmp_path):
    bag, _ = rig_bag(tmp_path / "rig.bag", "ros1")
    run_ingest(bag, tmp_path / "a", {})
    run_ingest(bag, tmp_path / "b", {"zstd_level": 9})
    for rel in ("events/davis.parquet", "imu/davis_imu.parquet"):
        a, b = tmp_path / "a" / rel, tmp_path / "b" / rel
        assert pq.read_table(a).equals(pq.read_table(b))
        meta = pq.ParquetFile(b).metadata.row_group(0).column(0)
        assert meta.compression == "ZSTD"
    with pytest.raises(ConfigError, match="zstd_level"):
        run_ingest(bag, tmp_path / "c", {"zstd_level": 40})
