"""Event decoders against rosbags' generic deserializer and against slow reference loops."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.ingest_bags import event_array, evt3_encode, evt3_reference, packet, store

from mmid.ingest import decoders as dec


@pytest.mark.parametrize("ros2", [False, True])
@pytest.mark.parametrize("pkg", ["dvs_msgs", "prophesee_event_msgs"])
def test_event_array_views_match_generic_deserialize(ros2, pkg):
    ts = store(ros2)
    rng = np.random.default_rng(2)
    segments, expect = [], []
    for n in (0, 1, 2, 37):  # zero, one and many events: the CDR first-event layout differs
        t = np.sort(rng.integers(10**12, 10**12 + 10**6, n))
        x, y, p = rng.integers(0, 346, n), rng.integers(0, 260, n), rng.integers(0, 2, n)
        msg = event_array(ts, pkg, t, x, y, p, stamp_us=123)
        mt = f"{pkg}/msg/EventArray"
        raw = ts.serialize_cdr(msg, mt) if ros2 else ts.serialize_ros1(msg, mt)
        h = dec.parse_event_array(raw, ros2)
        back = ts.deserialize_cdr(raw, mt) if ros2 else ts.deserialize_ros1(raw, mt)
        assert (h.count, h.width, h.height, h.stamp_us) == (n, 346, 260, 123)
        segments += dec.event_array_segments(raw, h, ros2)
        expect += [(e.ts.sec * 10**6 + e.ts.nanosec // 1000, e.x, e.y, int(e.polarity))
                   for e in back.events]
    cols = dec.decode_event_array_batch(segments, ros2)
    got = list(zip(cols["t"].tolist(), cols["x"].tolist(), cols["y"].tolist(),
                   cols["p"].tolist(), strict=True))
    assert got == expect
    assert cols["t"].dtype == np.int64 and cols["p"].dtype == np.uint8


@pytest.mark.parametrize("ros2", [False, True])
def test_whole_message_batch_decoder_matches_generic_deserialize(ros2):
    ts = store(ros2)
    rng = np.random.default_rng(3)
    mt = "dvs_msgs/msg/EventArray"
    raws, heads, expect = [], [], []
    for k, n in enumerate((3, 0, 1, 2, 250)):
        t = np.sort(rng.integers(-(10**7), 10**12, n)) if ros2 else np.sort(
            rng.integers(0, 10**12, n))  # CDR seconds are signed
        x, y, p = rng.integers(0, 346, n), rng.integers(0, 260, n), rng.integers(0, 2, n)
        msg = event_array(ts, "dvs_msgs", t, x, y, p, width=346 + k, stamp_us=100 + k)
        raw = ts.serialize_cdr(msg, mt) if ros2 else ts.serialize_ros1(msg, mt)
        back = ts.deserialize_cdr(raw, mt) if ros2 else ts.deserialize_ros1(raw, mt)
        raws.append(memoryview(raw))
        heads.append((100 + k, 260, 346 + k, n))
        expect += [(e.ts.sec * 10**6 + e.ts.nanosec // 1000, e.x, e.y, int(e.polarity))
                   for e in back.events]
    head, cols = dec.decode_event_array_messages(raws, ros2)
    assert [tuple(h) for h in head.tolist()] == heads
    got = list(zip(cols["t"].tolist(), cols["x"].tolist(), cols["y"].tolist(),
                   cols["p"].tolist(), strict=True))
    assert got == expect
    assert [cols[c].dtype for c in "txyp"] == [np.int64, np.uint16, np.uint16, np.uint8]
    # one message cut short: the batch is refused (the caller parses one by one)
    assert dec.decode_event_array_messages([raws[0], raws[4][:-20]], ros2) is None


@pytest.mark.parametrize("ros2", [False, True])
def test_packet_header_matches_generic_deserialize(ros2):
    ts = store(ros2)
    mt = "event_camera_msgs/msg/EventPacket"
    for fid in ("", "a", "abcd", "frame_7"):  # string lengths move the CDR alignment
        msg = packet(ts, bytes(range(10)), "evt3", 1_700_000_000_123_456, time_base=99, seq=5)
        msg.header.frame_id = fid
        raw = ts.serialize_cdr(msg, mt) if ros2 else ts.serialize_ros1(msg, mt)
        h = dec.parse_packet(raw, ros2)
        assert (h.stamp_us, h.frame_id, h.width, h.height, h.seq, h.time_base, h.encoding) == \
            (1_700_000_000_123_456, fid, 1280, 720, 5, 99, "evt3")
        assert bytes(raw[h.offset:h.offset + h.size]) == bytes(range(10))


def test_truncated_event_array_is_refused():
    ts = store(False)
    raw = ts.serialize_ros1(event_array(ts, "dvs_msgs", [1, 2, 3], [1, 2, 3], [1, 2, 3], [0, 1, 0]),
                            "dvs_msgs/msg/EventArray")
    with pytest.raises(dec.DecodeError, match="3 events need 39 bytes"):
        dec.parse_event_array(raw[:-5], False)


def _random_evt3_words(rng, n):
    """A word soup of every code, vectors included (denser than two events a word)."""
    codes = rng.choice([0x0, 0x2, 0x2, 0x3, 0x4, 0x5, 0x6, 0x6, 0x8, 0xA, 0xE, 0x7, 0x9, 0xB],
                       size=n)
    vals = rng.integers(0, 4096, n)
    vals[codes == 0x0] %= 720
    vals[codes == 0x2] = (vals[codes == 0x2] % 1280) | (vals[codes == 0x2] & 0x800)
    vals[codes == 0x3] = (vals[codes == 0x3] % 1200) | (vals[codes == 0x3] & 0x800)
    vals[codes == 0x4] = 0xFFF  # all twelve bits set: 12 events from one word
    return ((codes << 12) | vals).astype("<u2")


def test_evt3_kernel_matches_reference_across_message_boundaries():
    rng = np.random.default_rng(3)
    words = _random_evt3_words(rng, 20_000)
    cuts = np.sort(rng.choice(np.arange(1, len(words)), 40, replace=False))
    parts = np.split(words, cuts)
    d = dec.Evt3Decoder()
    got_cd, got_tr = [], []
    for k in range(0, len(parts), 7):  # batches of messages, state carried between calls
        cd, tr = d.decode([p.tobytes() for p in parts[k:k + 7]])
        got_cd += list(zip(cd["t"].tolist(), cd["x"].tolist(), cd["y"].tolist(), cd["p"].tolist(),
                           strict=True))
        got_tr += list(zip(tr["t"].tolist(), tr["p"].tolist(), tr["id"].tolist(), strict=True))
    ref_cd, ref_tr, _ = evt3_reference(words)
    assert got_cd == ref_cd and got_tr == ref_tr
    assert len(ref_cd) > 10_000
    assert d.counters[dec.C_UNKNOWN] == int(((words >> 12) == 0xB).sum())


def test_evt3_decoder_tells_where_each_messages_events_end():
    rng = np.random.default_rng(4)
    words = _random_evt3_words(rng, 20_000)
    cuts = np.sort(rng.choice(np.arange(1, len(words)), 60, replace=False))
    parts = [p.tobytes() for p in np.split(words, cuts)] + [b""]  # an empty one too
    whole = dec.Evt3Decoder()
    cd, _ = whole.decode(parts)
    one = dec.Evt3Decoder()
    counts = [one.decode([p])[0]["t"].size for p in parts]  # message by message
    assert whole.packet_events.tolist() == np.cumsum(counts).tolist()
    assert whole.packet_events[-1] == cd["t"].size > 1000


def test_evt3_unwraps_the_counter_and_counts_wraps():
    # a sensor sends TIME_HIGH every 4096 µs, so no wrap goes unseen
    t = np.array([(1 << 24) - 5, (1 << 24) - 1, (1 << 24) + 3, (1 << 24) + (1 << 23),
                  2 * (1 << 24) + 7])
    words = evt3_encode(t, [1, 2, 3, 4, 5], [5, 5, 5, 5, 5], [1, 0, 1, 0, 1])
    d = dec.Evt3Decoder()
    cd, _ = d.decode([words[:8], words[8:]])
    assert cd["t"].tolist() == t.tolist()
    assert d.counters[dec.C_WRAPS] == 2


def test_evt3_small_time_high_drop_is_not_a_wrap():
    words = np.array([0x8000 | 100, 0x6000 | 5, 0x0000 | 3, 0x2000 | 7,
                      0x8000 | 98, 0x6000 | 1, 0x2000 | 8], dtype="<u2")
    d = dec.Evt3Decoder()
    cd, _ = d.decode([words.tobytes()])
    assert cd["t"].tolist() == [(100 << 12) | 5, (98 << 12) | 1]
    assert d.counters[dec.C_HIGH_BACK] == 1 and d.counters[dec.C_WRAPS] == 0


def test_evt3_mid_packet_start_counts_orphans():
    # starts with a row and two events but no time yet, then a full time base
    words = np.array([0x0000 | 3, 0x2000 | 1, 0x4000 | 0xFFF, 0x8000 | 1, 0x6000 | 2,
                      0x2000 | 9], dtype="<u2")
    d = dec.Evt3Decoder()
    cd, _ = d.decode([words.tobytes()])
    assert cd["x"].tolist() == [9] and d.counters[dec.C_ORPHAN] == 13


def test_evt3_anchor_puts_time_in_the_header_clock():
    d = dec.Evt3Decoder()
    true_t = 5 * (1 << 24) + 1234  # sensor clock µs
    stamp = true_t + 3000  # the header a few ms later, same clock
    assert d.anchor_to(true_t % (1 << 24), stamp) + true_t % (1 << 24) == true_t


def test_mono_decoding():
    t_ns = np.array([0, 1000, 2500, 70_000])
    x, y, p = np.array([1, 639, 5, 0]), np.array([0, 479, 7, 32767]), np.array([1, 0, 1, 0])
    words = (t_ns.astype(np.uint64) | (x.astype(np.uint64) << 32) | (y.astype(np.uint64) << 48)
             | (p.astype(np.uint64) << 63)).astype("<u8")
    cols = dec.decode_mono_batch([words[:2].tobytes(), words[2:].tobytes()], [10_000, 20_000])
    assert cols["t"].tolist() == [10, 11, 22, 90]
    assert cols["x"].tolist() == x.tolist() and cols["y"].tolist() == y.tolist()
    assert cols["p"].tolist() == p.tolist()


def _caer_reference(payloads, bases):
    out, ex, pol, by = [], 0, 0, 0
    for pl, base in zip(payloads, bases, strict=True):
        high = low = 0
        for w in np.frombuffer(pl, "<u2").tolist():
            code, v = w >> 12, w & 0xFFF
            t = (base + ((high << 12) | low) * 1000) // 1000
            if code == 0:
                high = v
            elif code == 1:
                low = v
            elif code == 2:
                ex = v & 0x7FF
            elif code == 3:
                out.append((t, ex, v & 0x7FF, (v >> 11) & 1))
            elif code == 4:
                by, pol = v & 0x7FF, (v >> 11) & 1
            elif code == 5:
                out += [(t, ex, by + b, pol) for b in range(8) if (v >> b) & 1]
                by += 8
    return out


def test_libcaer_cmp_matches_reference():
    rng = np.random.default_rng(4)
    codes = rng.choice([0, 1, 1, 2, 3, 3, 4, 5], size=3000)
    vals = rng.integers(0, 4096, 3000)
    vals[codes == 2] %= 346
    vals[codes == 3] = (vals[codes == 3] % 260) | (vals[codes == 3] & 0x800)
    vals[codes == 4] = (vals[codes == 4] % 200) | (vals[codes == 4] & 0x800)
    words = ((codes << 12) | vals).astype("<u2")
    payloads = [words[:1000].tobytes(), words[1000:].tobytes()]
    bases = [1_000_000_000, 2_000_000_500]
    cols = dec.CaerCmpDecoder().decode(payloads, bases)
    got = list(zip(cols["t"].tolist(), cols["x"].tolist(), cols["y"].tolist(), cols["p"].tolist(),
                   strict=True))
    assert got == _caer_reference(payloads, bases)


@pytest.mark.parametrize("ros2", [False, True])
def test_span_decoder_reads_messages_in_place_at_any_alignment(ros2):
    # messages inside bigger buffers (a ROS 1 chunk: record headers between them), at every
    # byte offset modulo 4: the decoder's word views must land on each field
    ts = store(ros2)
    rng = np.random.default_rng(5)
    mt = "prophesee_event_msgs/msg/EventArray"
    spans, raws = [], []
    for _ in range(2):
        parts, starts, ends, pos = [], [], [], 0
        for n in (5, 0, 1, 64, 7, 300, 2):
            gap = bytes(int(rng.integers(0, 9)))
            t = np.sort(rng.integers(0, 10**12, n))
            msg = event_array(ts, "prophesee_event_msgs", t, rng.integers(0, 1280, n),
                              rng.integers(0, 720, n), rng.integers(0, 2, n), 1280, 720)
            raw = ts.serialize_cdr(msg, mt) if ros2 else ts.serialize_ros1(msg, mt)
            parts += [gap, raw]
            starts.append(pos + len(gap))
            ends.append(pos + len(gap) + len(raw))
            pos = ends[-1]
            raws.append(raw)
        spans.append((np.frombuffer(b"".join(parts), np.uint8), np.array(starts), np.array(ends)))
    assert {int(s) % 4 for _, st, _ in spans for s in st} == {0, 1, 2, 3}
    res = dec.decode_event_array_spans(spans, ros2)
    head, cols = dec.decode_event_array_messages(raws, ros2)  # joined: the reference layout
    segments = []
    for raw in raws:
        segments += dec.event_array_segments(raw, dec.parse_event_array(raw, ros2), ros2)
    ref = dec.decode_event_array_batch(segments, ros2)
    assert (res.head == head).all()
    for c in "txyp":
        assert res.cols[c].tolist() == cols[c].tolist() == ref[c].tolist()
    assert (res.max_x, res.max_y) == (int(ref["x"].max()), int(ref["y"].max()))
    assert dec.decode_event_array_spans([(spans[0][0], spans[0][1][:1], spans[0][1][:1])],
                                        ros2) is None  # an empty span is no message
