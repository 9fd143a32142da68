"""ROS 1 read chunk by chunk, event arrays fed as runs: the same results as one by one."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.ingest_bags import event_array, imu, store, write_bag
from rosbags.highlevel import AnyReader

from mmid.errors import BagError
from mmid.formats.rosmsgs import typestore
from mmid.ingest import run_ingest
from mmid.ingest.bagio import Bag, MessageRun, open_bag
from mmid.ingest.events import EventHandler
from mmid.ingest.pipeline import DUPLICATE_MEMORY, RecentMessages
from mmid.ingest.store import SortedWriter

DVS = ("/dvs/events", "dvs_msgs/msg/EventArray")
EVK4 = ("/prophesee/camera/cd_events_buffer", "prophesee_event_msgs/msg/EventArray")
IMU = ("/dvs/imu", "sensor_msgs/msg/Imu")


def _mixed_bag(path, chunk_bytes=6000):
    """Two event-array topics in bursts (long and short runs) with an IMU between them;
    re-sent messages 1, 5, 15 and 40 messages later, an event outside the sensor, a message
    from the past and empty messages; small chunks, so runs and batches cross chunks."""
    ts = store(False)
    rng = np.random.default_rng(7)
    msgs, raws = [], {DVS: [], EVK4: []}
    t_rec = 1_000_000
    for k in range(260):
        topic = EVK4 if (k // 9) % 3 == 2 else DVS  # bursts of 9 messages a topic
        w, h = (1280, 720) if topic is EVK4 else (346, 260)
        n = int(rng.integers(0, 40)) if k % 17 else 0
        t0 = 10_000_000 + 1000 * k - (600_000 if k == 150 else 0)
        t = np.sort(rng.integers(t0, t0 + 1000, n))
        x, y = rng.integers(0, w, n), rng.integers(0, h, n)
        if k == 90 and n:
            x[n // 2] = w  # outside the sensor
        pkg = "dvs_msgs" if topic is DVS else "prophesee_event_msgs"
        raw = ts.serialize_ros1(event_array(ts, pkg, t, x, y, rng.integers(0, 2, n),
                                            width=w, height=h, stamp_us=t0), topic[1])
        history = raws[topic]
        for back in (1, 5, 15, 40):  # re-send an earlier message of the topic
            if k % 23 == back % 7 and len(history) > back:
                t_rec += 100
                msgs.append((*topic, t_rec, history[-back]))
        history.append(raw)
        t_rec += 1000
        msgs.append((*topic, t_rec, raw))
        if k % 12 == 0:
            t_rec += 10
            msgs.append((*IMU, t_rec, imu(ts, t_rec // 1000, [0, 0, 1], [0, 0, 9.8])))
    return write_bag(path, "ros1", msgs, chunk_bytes=chunk_bytes)


def _outputs(out):
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file()}


@pytest.mark.parametrize("opts", [{}, {"decode_batch_events": 50, "row_group_rows": 1024,
                                       "sort_window_us": 20_000}])
def test_runs_give_the_one_by_one_results(tmp_path, monkeypatch, opts):
    bag = _mixed_bag(tmp_path / "m.bag")
    fed, added = [], []
    real_feed_run, real_add = EventHandler.feed_run, SortedWriter.add
    monkeypatch.setattr(EventHandler, "feed_run",
                        lambda self, run, i0: fed.append(len(run.times)) or
                        real_feed_run(self, run, i0))
    # the batches handed to the writers: the same messages end a batch either way
    monkeypatch.setattr(SortedWriter, "add",
                        lambda self, cols, where: added.append(
                            (self.path.name, cols["t"].tolist())) or real_add(self, cols, where))
    report = run_ingest(bag, tmp_path / "runs", opts)
    assert sum(fed) > 100 and max(fed) >= 8  # many messages went as runs
    runs_added = list(added)
    monkeypatch.setattr(Bag, "has_runs", property(lambda self: False))  # message by message
    fed.clear()
    added.clear()
    one = run_ingest(bag, tmp_path / "one", opts)
    assert fed == [] and added == runs_added and len(added) > (40 if opts else 2)
    assert report == one
    assert _outputs(tmp_path / "runs") == _outputs(tmp_path / "one")
    kinds = {r["kind"] for r in report["repairs"]}
    assert {"duplicate_messages", "out_of_sensor"} <= kinds
    assert ("late_events" in kinds) == bool(opts)  # rows released before the late message
    for policy in ("duplicates", "out_of_sensor", "late_events")[:3 if opts else 2]:
        bad = opts | {"policies": {policy: "error"}}
        monkeypatch.undo()
        with pytest.raises(BagError) as fast:
            run_ingest(bag, tmp_path / f"x_{policy}", bad)
        monkeypatch.setattr(Bag, "has_runs", property(lambda self: False))
        with pytest.raises(BagError) as slow:
            run_ingest(bag, tmp_path / f"y_{policy}", bad)
        assert str(fast.value) == str(slow.value)


@pytest.mark.parametrize("compression", [None, "lz4"])
def test_lean_ros1_index_is_rosbags_index(tmp_path, compression):
    bag = _mixed_bag(tmp_path / "m.bag")
    if compression:  # the same messages in compressed chunks
        with AnyReader([bag], default_typestore=typestore(False)) as r:
            msgs = [(c.topic, c.msgtype, t, raw) for c, t, raw in r.messages()]
        bag = write_bag(tmp_path / "c.bag", "ros1", msgs, compression=compression,
                        chunk_bytes=6000)
    with AnyReader([bag], default_typestore=typestore(False)) as r, open_bag(bag) as b:
        assert [(c.id, c.topic, c.msgcount) for c in r.connections] == \
            [(c.id, c.topic, c.count) for c in b.sources[0].connections]
        lean = b.sources[0].reader
        for cid, entries in r.readers[0].indexes.items():
            assert [tuple(e) for e in entries] == [tuple(e) for e in lean.indexes[cid]]
        for topics in ({DVS[0]}, {DVS[0], EVK4[0], IMU[0]}):
            conns = [c for c in r.connections if c.topic in topics]
            generic = [(c.topic, t, bytes(raw)) for c, t, raw in r.messages(connections=conns)]
            fast = [(topic, t, bytes(raw)) for topic, t, raw in b.messages(topics)]
            assert fast == generic


def test_damaged_record_is_named_by_position(tmp_path):
    bag = _mixed_bag(tmp_path / "m.bag", chunk_bytes=1 << 20)
    data = bytearray(bag.read_bytes())
    with open_bag(bag) as b:
        order = [(topic, t) for topic, t, _ in b.messages(set(b.topics))]
    # the 100th message record: its op=0x02 becomes 0x05
    pos = -1
    for _ in range(101):
        pos = data.index(b"op=\x02", pos + 1)
    data[pos + 3] = 5
    (tmp_path / "d.bag").write_bytes(bytes(data))
    with pytest.raises(BagError, match=rf"d\.bag: damaged or truncated recording, reading "
                                       rf"failed after message 100 \(record time "
                                       rf"{order[99][1]} ns\).*no message record"):
        run_ingest(tmp_path / "d.bag", tmp_path / "out", {})


def _run(chunk: bytes, spans: list[tuple[int, int]]) -> MessageRun:
    return MessageRun("/t", np.arange(len(spans), dtype=np.int64), chunk,
                      np.array([a for a, _ in spans], dtype=np.int64),
                      np.array([b for _, b in spans], dtype=np.int64))


def test_take_run_leaves_what_seen_one_by_one_leaves():
    rng = np.random.default_rng(1)
    pool = [bytes(rng.integers(0, 256, int(rng.choice([5, 300, 3000]))).astype(np.uint8))
            for _ in range(30)]
    taken = 0
    for trial in range(40):
        if trial == 0:  # held before a long run, sent again just out of reach within it
            seq = [pool[0]] + [bytes([k]) * 300 for k in range(DUPLICATE_MEMORY)] + \
                [pool[0], pool[1]]
        elif trial % 2:  # repeats at all distances
            seq = [pool[int(i)] for i in rng.integers(0, 30, 120)]
        else:  # all new, but one just out of reach: not a duplicate
            seq = [bytes([trial, k % 256]) * 200 + pool[0] for k in range(120)]
            seq[60] = seq[60 - DUPLICATE_MEMORY - 1]
        ref, runs = RecentMessages(), RecentMessages()
        pos = 0
        for n in ([1, 18] if trial == 0 else rng.integers(1, 40, 20).tolist()):
            part = seq[pos:pos + n]
            pos += n
            if not part:
                break
            want = [ref.seen(m) for m in part]
            spans, a = [], 0
            for m in part:
                spans.append((a, a + len(m)))
                a += len(m) + 2
            if runs.take_run(_run(b"xx".join(part), spans)):
                got = [False] * len(part)
                taken += 1
            else:
                got = [runs.seen(m) for m in part]
            assert got == want
            assert [(k, bytes(v)) for k, v in runs.by_key.items()] == \
                [(k, bytes(v)) for k, v in ref.by_key.items()]
            assert runs.held == ref.held
    assert taken > 20


def test_bag_that_cannot_be_mapped_is_read_with_read(tmp_path, monkeypatch):
    import mmap

    bag = _mixed_bag(tmp_path / "m.bag")
    run_ingest(bag, tmp_path / "mapped", {})

    def refuse(*_args, **_kwargs):
        raise OSError("no mmap here")

    monkeypatch.setattr(mmap, "mmap", refuse)
    run_ingest(bag, tmp_path / "read", {})
    assert _outputs(tmp_path / "read") == _outputs(tmp_path / "mapped")
