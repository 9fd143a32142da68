"""Bad input: each case is a BagError naming file, topic and position, or a counted repair."""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.ingest_bags import event_array, evt3_encode, image, packet, store, write_bag

from mmid.errors import BagError
from mmid.formats.frame_rows import read_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.ingest import run_ingest

DVS = ("/dvs/events", "dvs_msgs/msg/EventArray")


def dvs_bag(path, chunks, ts=None, fmt="ros1", extra=()):
    """A bag of dvs EventArray messages, one per (t, x, y, p) chunk, record time = last t."""
    ts = ts or store(fmt != "ros1")
    msgs = [(*DVS, 1000 * i + 1, event_array(ts, "dvs_msgs", *c)) for i, c in enumerate(chunks)]
    return write_bag(path, fmt, [*msgs, *extra])


def chunk(t0, n=10, x=None, y=None):
    t = np.arange(t0, t0 + n)
    return (t, np.full(n, 5) if x is None else x, np.full(n, 6) if y is None else y, t % 2)


def repairs(report, kind):
    return [r for r in report["repairs"] if r["kind"] == kind]


def test_truncated_bag_is_indexed_in_memory_or_refused_with_the_reindex_hint(tmp_path):
    bag = dvs_bag(tmp_path / "a.bag", [chunk(1000 * k) for k in range(50)])
    cut = tmp_path / "cut.bag"
    data = bag.read_bytes()[: bag.stat().st_size // 2]
    cut.write_bytes(data)
    # its index lay past the cut: the whole messages of the cut chunk are read, and said
    report = run_ingest(cut, tmp_path / "out", {})
    (rep,) = repairs(report, "ros1_indexed_in_memory")
    assert rep["policy"] == "repair" and "cut short" in rep["first_position"]
    (note,) = report["container"]["notes"]
    assert note["messages"] == 16 and "past its end" in note["meaning"]
    t = pq.read_table(tmp_path / "out" / "events" / "davis.parquet")["t"].to_numpy()
    assert t.tolist() == np.concatenate([chunk(1000 * k)[0] for k in range(16)]).tolist()
    assert cut.read_bytes() == data  # read, never written
    with pytest.raises(BagError, match=r"cut\.bag: the bag has no index.*rosbag reindex"):
        run_ingest(cut, tmp_path / "out2", {"policies": {"unindexed": "error"}})
    assert not (tmp_path / "out2").exists()


def test_corrupt_sqlite_bag_is_refused(tmp_path):
    bag = dvs_bag(tmp_path / "b", [chunk(0)], fmt="db3")
    db = next(bag.glob("*.db3"))
    data = bytearray(db.read_bytes())
    data[100:4000] = b"\xff" * 3900
    db.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r"\.db3|b: "):
        run_ingest(bag, tmp_path / "out", {})


def test_malformed_message_names_topic_and_message(tmp_path):
    ts = store(False)
    good = ts.serialize_ros1(event_array(ts, "dvs_msgs", *chunk(0)), DVS[1])
    bad = bytes(good[:-20])  # claims 10 events, carries fewer bytes
    bag = write_bag(tmp_path / "m.bag", "ros1", [(*DVS, 1, good), (*DVS, 2, bad)])
    with pytest.raises(BagError, match=r"m\.bag: topic /dvs/events: message 1 .*10 events need"):
        run_ingest(bag, tmp_path / "out", {})


def test_missing_required_topic_names_the_topics_tried(tmp_path):
    bag = dvs_bag(tmp_path / "a.bag", [chunk(0)])
    with pytest.raises(BagError, match=r"required stream 'evk4' missing.*"
                                       r"/prophesee/camera/cd_events_buffer, /event_camera/events"):
        run_ingest(bag, tmp_path / "out", {"required_streams": ["davis", "evk4"]})


def test_unknown_type_on_a_mapped_topic_is_refused(tmp_path):
    ts = store(False)
    msg = ts.types["std_msgs/msg/String"](data="hello")
    bag = write_bag(tmp_path / "u.bag", "ros1", [("/dvs/events", "std_msgs/msg/String", 1, msg)])
    with pytest.raises(BagError, match=r"topic /dvs/events: type std_msgs/msg/String cannot "
                                       r"feed events stream 'davis'"):
        run_ingest(bag, tmp_path / "out", {})


def test_unknown_event_encoding_is_refused(tmp_path):
    ts = store(True)
    msg = packet(ts, b"\0" * 8, "evt2", 0)
    bag = write_bag(tmp_path / "e", "mcap", [("/event_camera/events", "event_camera_msgs/msg/EventPacket", 1, msg)])
    with pytest.raises(BagError, match=r"topic /event_camera/events: message 0: event encoding "
                                       r"'evt2' is not supported"):
        run_ingest(bag, tmp_path / "out", {})


def test_empty_topic_warns_and_required_empty_topic_fails(tmp_path):
    ts = store(False)
    msgs = [(*DVS, k + 1, event_array(ts, "dvs_msgs", [], [], [], [], stamp_us=k + 1))
            for k in range(2)]
    bag = write_bag(tmp_path / "a.bag", "ros1", msgs)
    report = run_ingest(bag, tmp_path / "out", {})
    (rep,) = repairs(report, "empty_topic")
    assert rep["stream"] == "davis" and "no events" in rep["first_position"]
    assert report["streams"]["events"]["davis"]["empty_messages"] == 2
    assert pq.read_table(tmp_path / "out" / "events" / "davis.parquet").num_rows == 0
    with pytest.raises(BagError, match=r"topic /dvs/events: stream 'davis' is empty"):
        run_ingest(bag, tmp_path / "out2", {"required_streams": ["davis"]})
    with pytest.raises(BagError, match="is empty"):
        run_ingest(bag, tmp_path / "out3", {"policies": {"empty_topic": "error"}})


def test_time_going_backwards_within_the_window_is_sorted(tmp_path):
    bag = dvs_bag(tmp_path / "a.bag", [chunk(10_000), chunk(9_995), chunk(20_000)])
    report = run_ingest(bag, tmp_path / "out", {})
    t = pq.read_table(tmp_path / "out" / "events" / "davis.parquet")["t"].to_numpy()
    assert np.all(np.diff(t) >= 0) and len(t) == 30
    assert report["streams"]["events"]["davis"]["reordered"] == 10  # older than 10_009
    assert report["repairs"] == []


def test_time_going_backwards_beyond_the_window_is_a_counted_drop_or_an_error(tmp_path):
    chunks = [chunk(1_000_000 + 10_000 * k, n=100) for k in range(20)]
    chunks.insert(16, chunk(100))  # a message a second in the past, after rows were written
    bag = dvs_bag(tmp_path / "a.bag", chunks)
    # batches of ~5 messages: the position must still name the one message
    opts = {"sort_window_us": 1000, "row_group_rows": 1024, "decode_batch_events": 500}
    report = run_ingest(bag, tmp_path / "out", opts)
    (rep,) = repairs(report, "late_events")
    assert rep["count"] == 10 and rep["policy"] == "drop"
    assert "topic /dvs/events: message 16 " in rep["first_position"]
    assert report["streams"]["events"]["davis"]["count"] == 2000
    with pytest.raises(BagError, match=r"topic /dvs/events: message 16 .*10 davis events go "
                                       r"back in time"):
        run_ingest(bag, tmp_path / "out2", opts | {"policies": {"late_events": "error"}})


def test_duplicated_messages_are_dropped_and_counted(tmp_path):
    ts = store(False)
    raw = ts.serialize_ros1(event_array(ts, "dvs_msgs", *chunk(0)), DVS[1])
    raw2 = ts.serialize_ros1(event_array(ts, "dvs_msgs", *chunk(100)), DVS[1])
    bag = write_bag(tmp_path / "d.bag", "ros1", [(*DVS, 1, raw), (*DVS, 2, raw), (*DVS, 3, raw2)])
    report = run_ingest(bag, tmp_path / "out", {})
    (rep,) = repairs(report, "duplicate_messages")
    assert rep["count"] == 1 and "message 1 " in rep["first_position"]
    assert report["streams"]["events"]["davis"]["count"] == 20
    assert report["topics"]["/dvs/events"]["duplicates"] == 1
    with pytest.raises(BagError, match=r"topic /dvs/events: message 1 .*duplicate"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"duplicates": "error"}})


def test_duplicated_frames_shrink_the_frame_array(tmp_path):
    ts = store(False)
    imgs = [np.full((4, 5), k, np.uint8) for k in range(3)]
    raws = [ts.serialize_ros1(image(ts, im, "mono8", 100 * k), "sensor_msgs/msg/Image")
            for k, im in enumerate(imgs)]
    topic = ("/dvs/image_raw", "sensor_msgs/msg/Image")
    bag = write_bag(tmp_path / "f.bag", "ros1", [(*topic, 1, raws[0]), (*topic, 2, raws[1]),
                                                 (*topic, 3, raws[1]), (*topic, 4, raws[2])])
    run_ingest(bag, tmp_path / "out", {})
    arr = read_frames(IngestLayout(tmp_path / "out"), "davis")
    assert arr.shape == (3, 4, 5) and arr[:, 0, 0].tolist() == [0, 1, 2]


def test_events_outside_the_sensor(tmp_path):
    x = np.array([1, 2, 346, 4, 5, 6, 7, 8, 9, 10])
    bag = dvs_bag(tmp_path / "a.bag", [chunk(0), chunk(100, x=x)])
    report = run_ingest(bag, tmp_path / "out", {})
    (rep,) = repairs(report, "out_of_sensor")
    assert rep["count"] == 1 and "message 1 " in rep["first_position"]
    assert "event 2" in rep["first_position"]
    assert report["streams"]["events"]["davis"]["count"] == 19
    with pytest.raises(BagError, match=r"topic /dvs/events: message 1 .*event 2: event at "
                                       r"x=346 y=6 outside the 346x260 sensor"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"out_of_sensor": "error"}})


def _evt3_bag(path, payloads, stamps):
    ts = store(True)
    mt = "event_camera_msgs/msg/EventPacket"
    msgs = [("/event_camera/events", mt, 1000 + i, packet(ts, pl, "evt3", s))
            for i, (pl, s) in enumerate(zip(payloads, stamps, strict=True))]
    return write_bag(path, "mcap", msgs)


def test_evt3_starting_mid_packet_counts_orphans(tmp_path):
    t = np.arange(5000, 5020)
    words = evt3_encode(t, np.arange(20), np.full(20, 3), t % 2)
    # drop the leading TIME_HIGH, TIME_LOW, ADDR_Y words (6 bytes): it starts mid-packet
    bag = _evt3_bag(tmp_path / "e", [words[6:], evt3_encode([9000], [1], [2], [1])], [5000, 9000])
    report = run_ingest(bag, tmp_path / "out", {})
    (rep,) = repairs(report, "evt3_orphans")
    assert rep["count"] == 20  # no time base until the second message
    assert report["streams"]["events"]["evk4"]["count"] == 1
    assert "topic /event_camera/events: messages 0..1" in rep["first_position"]
    with pytest.raises(BagError, match=r"topic /event_camera/events: messages 0..1 .*evt3 events "
                                       r"before the stream has a time base"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"evt3_orphans": "error"}})


def test_evt3_counter_wrap_gives_continuous_time(tmp_path):
    wrap = 1 << 24
    base = 7 * wrap  # the sensor clock is far past its first wrap
    ts_ = [np.arange(base + wrap - 3000, base + wrap, 500), np.arange(base + wrap, base + wrap + 3000, 500)]
    payloads = [evt3_encode(t, t % 100, t % 50, t % 2) for t in ts_]
    # the first message's stamp (sensor clock) lies past the wrap that comes next
    bag = _evt3_bag(tmp_path / "e", payloads, [base + wrap + 100, base + wrap + 3100])
    report = run_ingest(bag, tmp_path / "out", {})
    t = pq.read_table(tmp_path / "out" / "events" / "evk4.parquet")["t"].to_pylist()
    assert t == np.concatenate(ts_).tolist()
    assert report["streams"]["events"]["evk4"]["evt3"]["counter_wraps"] == 1


def test_frame_stamps_going_backwards(tmp_path):
    ts = store(False)
    topic = ("/dvs/image_raw", "sensor_msgs/msg/Image")
    stamps = [100, 300, 200, 400]
    msgs = [(*topic, k + 1, image(ts, np.full((2, 2), k, np.uint8), "mono8", s))
            for k, s in enumerate(stamps)]
    bag = write_bag(tmp_path / "f.bag", "ros1", msgs)
    report = run_ingest(bag, tmp_path / "out", {})
    (rep,) = repairs(report, "frame_stamps_backwards")
    assert rep["count"] == 1 and "frame 2" in rep["first_position"]
    table = pq.read_table(tmp_path / "out" / "frames" / "davis.parquet").to_pydict()
    assert table["t"] == [100, 200, 300, 400] and table["index"] == [0, 2, 1, 3]
    with pytest.raises(BagError, match=r"topic /dvs/image_raw: frame 2: header stamp goes back"):
        run_ingest(bag, tmp_path / "out2", {"policies": {"frame_stamps_backwards": "error"}})


def test_bag_path_errors(tmp_path):
    with pytest.raises(BagError, match="no such file"):
        run_ingest(tmp_path / "nope.bag", tmp_path / "out", {})
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(BagError, match="unknown recording format"):
        run_ingest(tmp_path / "x.txt", tmp_path / "out", {})
    d = tmp_path / "two"
    d.mkdir()
    bag = dvs_bag(tmp_path / "a.bag", [chunk(0)])
    shutil.copy(bag, d / "a.bag")
    shutil.copy(bag, d / "b.bag")
    # two files of one recording that overlap entirely: the overlap is said, and the
    # second file's messages are duplicates of the first's (dropped and counted)
    report = run_ingest(d, tmp_path / "out", {})
    splits = report["container"]["splits"]
    assert [s["gap_ns"] for s in splits] == [None, -(splits[0]["end_ns"] - splits[0]["start_ns"])]
    assert report["topics"]["/dvs/events"]["duplicates"] == 1
    dvs_bag(d / "c", [chunk(0)], fmt="db3")
    shutil.copy(next((d / "c").glob("*.db3")), d / "c.db3")
    with pytest.raises(BagError, match="holds ROS 1 bags and rosbag2 storage files"):
        run_ingest(d, tmp_path / "out2", {})


def test_duplicate_memory_is_bounded():
    from mmid.ingest.pipeline import RecentMessages

    r = RecentMessages()
    for i in range(40):
        assert not r.seen(bytes([i]) * 10)
    assert len(r.by_key) == 16 and r.seen(bytes([39]) * 10)
    assert not r.seen(bytes([0]) * 10)  # fell out of the last 16
    big = RecentMessages()
    assert not big.seen(b"a" * (5 << 20)) and not big.seen(b"b" * (5 << 20))
    assert big.held == 5 << 20 and big.seen(b"b" * (5 << 20))  # only the last big one kept
