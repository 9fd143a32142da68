"""Helpers for the ingest tests: tiny bags built with rosbags writers, an evt3 encoder and an
independent, slow evt3 reference decoder (a plain per-word loop after Prophesee's EVT 3.0
description), plus tests of the helpers themselves."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.ingest_bags import event_array, evt3_encode, evt3_reference, store, write_bag


def test_reference_decoder_inverts_the_encoder():
    rng = np.random.default_rng(1)
    t = np.sort(rng.integers(0, 3 * (1 << 24), 500))  # two counter wraps
    x, y, p = rng.integers(0, 1280, 500), rng.integers(0, 720, 500), rng.integers(0, 2, 500)
    cd, trig, _ = evt3_reference(np.frombuffer(evt3_encode(t, x, y, p, [(t[10], 1, 3)]), "<u2"))
    assert [c[0] for c in cd] == list(t)
    assert [c[1] for c in cd] == list(x) and [c[3] for c in cd] == list(p)
    assert trig == [(int(t[10]), 1, 3)]


def test_write_bag_round_trips(tmp_path):
    from rosbags.highlevel import AnyReader

    ts = store(False)
    msg = event_array(ts, "dvs_msgs", [5, 6], [1, 2], [3, 4], [0, 1])
    bag = write_bag(tmp_path / "a.bag", "ros1", [("/dvs/events", "dvs_msgs/msg/EventArray", 1, msg)])
    with AnyReader([bag]) as r:
        (m,) = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()]
    assert [e.x for e in m.events] == [1, 2]


@pytest.mark.parametrize("shuffle", [False, True])
def test_sorted_writer_matches_a_stable_sort(tmp_path, shuffle):
    import concurrent.futures as cf

    import pyarrow.parquet as pq

    from mmid.ingest.store import EVENT_SCHEMA, SortedWriter

    rng = np.random.default_rng(4)
    n = 5000
    t = np.sort(rng.integers(0, 20_000, n))  # many ties
    if shuffle:  # messages overlapping by up to 300 µs: put in place by the window
        t = t + rng.integers(0, 300, n)
    cols = {"t": t.astype(np.int64), "x": np.arange(n, dtype=np.uint16),
            "y": rng.integers(0, 260, n).astype(np.uint16),
            "p": rng.integers(0, 2, n).astype(np.uint8)}
    with cf.ThreadPoolExecutor(1) as ex:
        w = SortedWriter(tmp_path / "e.parquet", EVENT_SCHEMA, window_us=1000,
                         row_group_rows=300, late_policy="error", what="events",
                         executor=ex, index_step_us=100)
        cuts = np.sort(rng.choice(np.arange(1, n), 40, replace=False))
        for part in np.split(np.arange(n), cuts):
            w.add({k: v[part] for k, v in cols.items()}, str)
        stats = w.close()
    order = np.argsort(cols["t"], kind="stable")
    table = pq.read_table(tmp_path / "e.parquet")
    for k in "txyp":
        assert np.array_equal(table.column(k).to_numpy(), cols[k][order]), k
    assert stats["count"] == n and stats["late_dropped"] == 0
    assert (stats["reordered"] > 0) == shuffle
    st = cols["t"][order]
    index = w.index()
    bounds = st[0] + 100 * np.arange(len(index) - 1)
    assert np.array_equal(index[:-1], np.searchsorted(st, bounds)) and index[-1] == n
    assert pq.ParquetFile(tmp_path / "e.parquet").metadata.num_row_groups == -(-n // 300)

