"""Ingest throughput and peak memory, side by side with rosbags' generic deserialize.

    .venv/bin/python benchmarks/bench_ingest.py [--events 20e6] [--big 100e6] [--out DIR]
        [--before OLD/src] [--repeat N] [--sections throughput,memory,twin,process]

Writes synthetic bags made of numpy-built raw messages (no Python object per event), then for
each case runs, in a fresh subprocess each:

- ``ingest``: ``mmid.ingest.run_ingest`` end to end (decode, sort, zstd Parquet, index);
- ``decode``: the same message loop and batch decoders without writing anything;
- ``generic``: rosbags' ``deserialize_ros1/cdr`` plus numpy arrays from the message objects
  (what reading events "the usual way" costs), over the first messages only;
- with ``--before``: ``ingest`` again with ``mmid`` imported from an older source tree.

Once-per-process costs (imports, typestores, loading the numba kernels) are paid before the
clock starts. Each rate is given per second of wall time and per CPU-second of the process;
the ``2-core bound`` divides the events by the larger of the reading/decoding thread's CPU
time and half the process's (the Parquet row groups are encoded on two threads): what two
otherwise idle cores would reach with everything overlapping fully (the box this runs on is
shared, so under load wall rates mostly measure the load).

Cases: ROS 1 dvs_msgs/EventArray with 50k events a message; ROS 1 prophesee_event_msgs
EventArray in 100 µs packets at 10 Mev/s (a fast head turn: 1000 events a packet) and at the
dataset's mean EVK4 rate, 2.65 Mev/s (265 events a packet); ROS 2 mcap
dvs_msgs/EventArray (CDR); ROS 2 mcap event_camera_msgs/EventPacket evt3, 1 ms packets.
Then peak RSS of ingesting a 100M-event ROS 1 recording. Prints a Markdown table.

``twin``: a compressed recording against its raw twin (the same mmid.synth recording, colour
as JPEG and depth as compressedDepth PNG through image_transport, or rgb8 and 16UC1), each
ingested in a fresh process as above, in turns; the ratio of their times.

``process``: the whole ``mmid ingest BAG OUT`` process, as a user runs it (the console
script, from its start to its exit, imports included), on a recording of the paper's length
(10.7 s, 28M EVK4 events, prophesee_event_msgs EventArray in 265-event packets and in 50k-event
messages), against rosbags' generic deserialize of the same topic (its rate over the first
``--generic-events`` events, in a process of its own after its imports, for the whole topic);
and the fixed per-process cost: the same command on a one-message recording of the topic.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import json
import os
import platform
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

_ROS1_EVENT = np.dtype({"names": ["x", "y", "sec", "nsec", "p"],
                        "formats": ["<u2", "<u2", "<u4", "<u4", "u1"],
                        "offsets": [0, 2, 4, 8, 12], "itemsize": 13})
_CDR_EVENT = np.dtype({"names": ["x", "y", "sec", "nsec", "p"],
                       "formats": ["<u2", "<u2", "<i4", "<u4", "u1"],
                       "offsets": [0, 2, 6, 10, 14], "itemsize": 16})


def _events(rng: np.random.Generator, n: int, t0: int, rate: float, w: int, h: int):
    dt = rng.exponential(1e6 / rate, n)
    t = (t0 + np.cumsum(dt)).astype(np.int64)
    return t, rng.integers(0, w, n), rng.integers(0, h, n), rng.integers(0, 2, n)


def _ros1_array(seq: int, t, x, y, p, w: int, h: int) -> bytes:
    rows = np.zeros(len(t), _ROS1_EVENT)
    rows["x"], rows["y"], rows["p"] = x, y, p
    rows["sec"], rows["nsec"] = t // 1_000_000, (t % 1_000_000) * 1000
    st = int(t[0])
    head = struct.pack("<III", seq, st // 1_000_000, (st % 1_000_000) * 1000)
    head += struct.pack("<I", 3) + b"cam" + struct.pack("<III", h, w, len(t))
    return head + rows.tobytes()


def _cdr_array(t, x, y, p, w: int, h: int) -> bytes:
    rows = np.zeros(len(t), _CDR_EVENT)
    rows["x"], rows["y"], rows["p"] = x, y, p
    rows["sec"], rows["nsec"] = t // 1_000_000, (t % 1_000_000) * 1000
    st = int(t[0])
    head = b"\0\1\0\0" + struct.pack("<iI", st // 1_000_000, (st % 1_000_000) * 1000)
    head += struct.pack("<I", 4) + b"cam\0" + struct.pack("<III", h, w, len(t))
    first = rows[:1].tobytes()
    first = first[:4] + first[6:15]  # the first event packed 4-aligned: 13 bytes + 1 pad
    return head + first + b"\0" + rows[1:].tobytes()[:-1]


def write_case(path: Path, case: str, n_events: int, seed: int = 0) -> dict:
    """Write one benchmark bag; returns its description."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    from mmid.formats.rosmsgs import typestore

    rng = np.random.default_rng(seed)
    spec = {
        "ros1_dvs_50k": dict(ros2=False, per=50_000, rate=2e6, w=346, h=260,
                             topic="/dvs/events", type="dvs_msgs/msg/EventArray"),
        "ros1_prophesee_100us": dict(ros2=False, per=1000, rate=10e6, w=1280, h=720,
                                     topic="/prophesee/camera/cd_events_buffer",
                                     type="prophesee_event_msgs/msg/EventArray"),
        "ros1_prophesee_100us_mean": dict(ros2=False, per=265, rate=2.65e6, w=1280, h=720,
                                          topic="/prophesee/camera/cd_events_buffer",
                                          type="prophesee_event_msgs/msg/EventArray"),
        # the paper's EVK4 recording: 28M events over 10.7 s
        "evk4_paper_265": dict(ros2=False, per=265, rate=28e6 / 10.7, w=1280, h=720,
                               topic="/prophesee/camera/cd_events_buffer",
                               type="prophesee_event_msgs/msg/EventArray"),
        "evk4_paper_50k": dict(ros2=False, per=50_000, rate=28e6 / 10.7, w=1280, h=720,
                               topic="/prophesee/camera/cd_events_buffer",
                               type="prophesee_event_msgs/msg/EventArray"),
        "mcap_dvs_cdr": dict(ros2=True, per=10_000, rate=2e6, w=346, h=260,
                             topic="/dvs/events", type="dvs_msgs/msg/EventArray"),
        "mcap_evt3_1ms": dict(ros2=True, per=10_000, rate=10e6, w=1280, h=720,
                              topic="/event_camera/events",
                              type="event_camera_msgs/msg/EventPacket"),
    }[case]
    ros2 = spec["ros2"]
    if ros2:
        writer = Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP)
    else:
        writer = Writer1(path)
    ts = typestore(ros2)
    if case == "mcap_evt3_1ms":
        from mmid.synth.messages import event_packet, evt3_encode
    per, t0, n_msgs = spec["per"], 100_000_000, max(1, n_events // spec["per"])
    with writer:
        conn = writer.add_connection(spec["topic"], spec["type"], typestore=ts)
        for k in range(n_msgs):
            t, x, y, p = _events(rng, per, t0, spec["rate"], spec["w"], spec["h"])
            t0 = int(t[-1]) + 1
            if case == "mcap_evt3_1ms":
                raw = event_packet(True, int(t[0]), "evk4", k, spec["h"], spec["w"],
                                   evt3_encode(t, x, y, p))
            elif ros2:
                raw = _cdr_array(t, x, y, p, spec["w"], spec["h"])
            else:
                raw = _ros1_array(k, t, x, y, p, spec["w"], spec["h"])
            writer.write(conn, (int(t[-1]) + 500) * 1000, raw)
    return {"case": case, "events": n_msgs * per, "messages": n_msgs,
            "events_per_message": per, "msgtype": spec["type"], "ros2": ros2}


# ---------------------------------------------------------------------------------------------
# what each subprocess runs

def _child(mode: str, bag: str, out: str, limit: int) -> None:
    import resource

    # once-per-process costs happen before the clock starts: imports (pyarrow, jsonschema),
    # the typestores, the numba kernels' first load from the cache
    from rosbags.highlevel import AnyReader  # noqa: F401

    import mmid.ingest.report  # noqa: F401
    from mmid.formats.rosmsgs import typestore
    from mmid.ingest import decoders as dec
    from mmid.ingest import store
    from mmid.ingest.pipeline import default_options

    typestore(False)
    typestore(True)
    default_options({})
    dec.Evt3Decoder().decode([b"\x00\x80"])
    dec.CaerCmpDecoder().decode([b"\x00\x00"], [0])
    # (guarded: --before runs this on an older tree that may lack them)
    if hasattr(dec, "decode_event_array_messages"):
        dec.decode_event_array_messages([bytes(16)], False)
    dec.decode_event_array_batch([bytes(13)], False)
    if hasattr(store, "_scan_times"):
        store._scan_times(np.zeros(1, np.int64), 0, 0)
    from mmid.ingest import bagio, pipeline

    if hasattr(bagio, "_locate_records"):
        one = np.zeros(1, np.int64)
        bagio._locate_records(np.zeros(8, np.uint8), np.zeros(1, np.uint32), one, one)
        pipeline._repeats_within(np.zeros(8, np.uint8), one, one, 16)
    try:
        from mmid.formats import pqint
    except ImportError:  # an older tree, written through pyarrow
        pqint = None
    if pqint is not None:
        for dtype in (np.int64, np.uint16, np.uint8):
            pqint.dbp_encode(np.zeros(2, dtype), dtype == np.int64,
                             np.zeros(pqint.max_encoded_size(2), np.uint8))
    t_start = time.perf_counter()
    cpu_start = time.process_time()  # all threads of the process
    main_start = time.thread_time()  # this (the reading and decoding) thread only
    events = 0
    if mode == "ingest":
        from mmid.ingest import run_ingest

        report = run_ingest(Path(bag), Path(out), {})
        events = sum(s["count"] for s in report["streams"]["events"].values())
    elif mode == "decode":
        events = _decode_only(Path(bag))
    else:
        events = _generic(Path(bag), limit)
    elapsed = time.perf_counter() - t_start
    cpu = time.process_time() - cpu_start
    main_cpu = time.thread_time() - main_start
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"events": events, "seconds": elapsed, "cpu_seconds": cpu,
                      "main_cpu_seconds": main_cpu, "peak_rss": rss}))


def _decode_only(bag: Path) -> int:
    """The ingest message loop and batch decoders, the decoded columns thrown away."""
    from mmid.ingest import decoders as dec
    from mmid.ingest.bagio import open_bag

    n = 0
    with open_bag(bag) as b:
        (topic,) = b.topics
        msgtype = b.topics[topic].msgtype
        cdr = b.ros2
        evt3 = dec.Evt3Decoder()
        batch, events = [], 0
        if getattr(b, "has_runs", False) and not msgtype.endswith("EventPacket"):
            # ROS 1 event arrays, as ingest reads them: whole chunks' runs, decoded in place
            for run in b.message_runs({topic}):
                batch.append((np.frombuffer(run.data, np.uint8), run.starts, run.ends))
                events += int((run.ends - run.starts).sum()) // 13
                if events >= 262_144:
                    n += len(dec.decode_event_array_spans(batch, cdr).cols["t"])
                    batch, events = [], 0
            if batch:
                n += len(dec.decode_event_array_spans(batch, cdr).cols["t"])
            return n
        for _, _, raw in b.messages({topic}):
            if msgtype.endswith("EventPacket"):
                h = dec.parse_packet(raw, cdr)
                batch.append(memoryview(raw)[h.offset:h.offset + h.size])
                events += h.size // 2
            else:  # whole messages, as ingest batches them
                batch.append(raw)
                events += len(raw) // 13
            if events >= 262_144:
                n += _decode(batch, msgtype, cdr, evt3)
                batch, events = [], 0
        n += _decode(batch, msgtype, cdr, evt3)
    return n


def _decode(batch: list, msgtype: str, cdr: bool, evt3) -> int:
    from mmid.ingest import decoders as dec

    if not batch:
        return 0
    if msgtype.endswith("EventPacket"):
        cols, _ = evt3.decode(batch)
    else:
        _, cols = dec.decode_event_array_messages(batch, cdr)
    return len(cols["t"])


def _generic(bag: Path, limit: int) -> int:
    """rosbags' generic deserializer, then numpy columns from the objects (first messages)."""
    from rosbags.highlevel import AnyReader

    from mmid.formats.rosmsgs import typestore

    ros2 = bag.suffix != ".bag"
    n = 0
    with AnyReader([bag], default_typestore=typestore(ros2)) as r:
        for c, _, raw in r.messages():
            msg = r.deserialize(raw, c.msgtype)
            if c.msgtype.endswith("EventPacket"):
                # no generic evt3 decoder exists: a per-word Python loop is the generic path
                sys.path.insert(0, str(ROOT / "tests"))
                from test_ingest_util import evt3_reference

                cd, _, _ = evt3_reference(np.frombuffer(msg.events.tobytes(), "<u2"))
                n += len(cd)
            else:
                ev = msg.events
                t = np.array([e.ts.sec * 1_000_000 + e.ts.nanosec // 1000 for e in ev], np.int64)
                x = np.array([e.x for e in ev], np.uint16)
                y = np.array([e.y for e in ev], np.uint16)
                p = np.array([e.polarity for e in ev], np.uint8)
                n += len(t) + 0 * (len(x) + len(y) + len(p))
            if n >= limit:
                break
    return n


def run_process(bag: Path, out: Path) -> dict:
    """``mmid ingest BAG OUT`` as a user runs it: wall seconds from start to exit, and the
    CPU-seconds of the process (all threads)."""
    import resource

    exe = Path(sys.executable).with_name("mmid")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "mmid.cli"]
    shutil.rmtree(out, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run([*cmd, "ingest", str(bag), str(out)], check=True, capture_output=True,
                   env={**os.environ, "PYTHONWARNINGS": "ignore"})
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    report = json.loads((out / "report.json").read_text())
    shutil.rmtree(out, ignore_errors=True)
    return {"seconds": wall, "cpu_seconds": cpu,
            "events": sum(s["count"] for s in report["streams"]["events"].values())}


def write_twins(scratch: Path, seconds: float, scale: float) -> dict[str, Path]:
    """One mmid.synth recording written raw (rgb8, 16UC1) and compressed (image_transport
    JPEG colour, compressedDepth PNG depth): the same messages otherwise."""
    import dataclasses

    from mmid.rig import load_rig
    from mmid.synth import make_arrays
    from mmid.synth.spec import resolve_recorder
    from mmid.synth.writer import write_bag

    spec = {"id": "twin", "seed": 7, "duration_s": seconds, "bag_format": "ros1",
            "scale": {"d435i_color": scale, "d435i_depth": scale, "davis": 1.0, "evk4": 0.25}}
    rec = make_arrays(spec, load_rig(ROOT / "calibration" / "rig.yaml"))
    bags = {}
    for name, recorder in (("raw", None), ("compressed", "color=jpeg;depth=png")):
        r = rec if recorder is None else dataclasses.replace(
            rec, spec=dict(rec.spec, recorder=resolve_recorder(recorder, "bench")))
        bags[name], _ = write_bag(r, scratch / f"twin_{name}")
    return bags


def twin_section(scratch: Path, seconds: float, scale: float, repeat: int) -> None:
    bags = write_twins(scratch, seconds, scale)
    res: dict[str, dict | None] = {"raw": None, "compressed": None}
    for _ in range(repeat):  # in turns
        for name, bag in bags.items():
            res[name] = _best(res[name], run_child("ingest", bag, scratch / f"twin_{name}_out"))
            shutil.rmtree(scratch / f"twin_{name}_out", ignore_errors=True)
    raw, comp = res["raw"], res["compressed"]
    size = {n: sum(f.stat().st_size for f in b.parent.glob("*.bag")) for n, b in bags.items()}
    print(f"\nCompressed vs raw twin: {seconds:g} s mmid.synth recording, D435i colour "
          f"{int(1920 * scale)}x{int(1080 * scale)} and depth {int(1280 * scale)}x"
          f"{int(720 * scale)} at 30 Hz, DAVIS and EVK4 events ({raw['events']:,}); best of "
          f"{repeat}, in turns\n")
    print("| twin | bag MiB | ingest s (wall) | ingest CPU-s | compressed / raw (wall) "
          "| compressed / raw (CPU) |\n|---|---|---|---|---|---|")
    for name, r in (("raw (rgb8, 16UC1)", raw), ("compressed (JPEG, compressedDepth PNG)", comp)):
        ratio = ("-", "-") if r is raw else (f"{comp['seconds'] / raw['seconds']:.2f}x",
                                            f"{comp['cpu_seconds'] / raw['cpu_seconds']:.2f}x")
        key = "raw" if r is raw else "compressed"
        print(f"| {name} | {size[key] / 2**20:.1f} | {r['seconds']:.2f} | {r['cpu_seconds']:.2f} "
              f"| {ratio[0]} | {ratio[1]} |", flush=True)


def process_section(scratch: Path, events: int, generic_events: int, repeat: int) -> None:
    print(f"\nWhole process: `mmid ingest BAG OUT` from start to exit, best of {repeat} in turns; "
          "generic: rosbags' deserialize (its rate over the first "
          f"{generic_events:,} events, after its imports) for the whole topic; start-up: the "
          "same command on a one-message recording of the topic\n")
    print("| case | events | messages | process s (CPU-s) | start-up s (CPU-s) "
          "| in-process ingest s | generic s for the topic (CPU-s) | process / generic, wall "
          "(CPU) | in-process / generic |\n|---|---|---|---|---|---|---|---|---|")
    for case in ("evk4_paper_50k", "evk4_paper_265"):
        bag = scratch / f"{case}.bag"
        one = scratch / f"{case}_one.bag"
        desc = write_case(bag, case, events)
        write_case(one, case, 1)
        out = scratch / f"{case}_out"
        proc = start = inproc = gen = None
        for _ in range(repeat):
            proc = _best(proc, run_process(bag, out))
            start = _best(start, run_process(one, out))
            inproc = _best(inproc, run_child("ingest", bag, out))
            shutil.rmtree(out, ignore_errors=True)
            gen = _best(gen, run_child("generic", bag, out, generic_events))
        n = desc["events"]
        gen_s = n * gen["seconds"] / gen["events"]
        gen_cpu = n * gen["cpu_seconds"] / gen["events"]
        print(f"| {case} | {n:,} | {desc['messages']:,} | {proc['seconds']:.2f} "
              f"({proc['cpu_seconds']:.2f}) | {start['seconds']:.2f} ({start['cpu_seconds']:.2f}) "
              f"| {inproc['seconds']:.2f} | {gen_s:.1f} ({gen_cpu:.1f}) "
              f"| {gen_s / proc['seconds']:.0f}x ({gen_cpu / proc['cpu_seconds']:.0f}x) "
              f"| {gen_s / inproc['seconds']:.0f}x |", flush=True)
        _remove(bag)
        _remove(one)


def run_child(mode: str, bag: Path, out: Path, limit: int = 0, src: Path | None = None) -> dict:
    """One measurement in a fresh interpreter; ``src``: import mmid from that tree instead."""
    cmd = [sys.executable, __file__, "--child", mode, str(bag), str(out), str(limit)]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    if src is not None:
        env["PYTHONPATH"] = str(src)
    res = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
    return json.loads(res.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------------------------

def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=float, default=20e6, help="events per throughput case")
    ap.add_argument("--big", type=float, default=100e6, help="events of the memory case (0: skip)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs of each measurement; the fastest (wall) is reported")
    ap.add_argument("--generic-events", type=float, default=300_000,
                    help="events the generic deserializer is timed over")
    ap.add_argument("--out", type=Path, default=None, help="scratch directory")
    ap.add_argument("--cases", default="ros1_dvs_50k,ros1_prophesee_100us,"
                    "ros1_prophesee_100us_mean,mcap_dvs_cdr,mcap_evt3_1ms",
                    help="comma-separated cases")
    ap.add_argument("--before", type=Path, default=None,
                    help="also time ingest with mmid imported from this older src/ tree "
                         "(e.g. a `git archive` of an earlier commit), same bags, same run")
    ap.add_argument("--sections", default="throughput,memory,twin,process",
                    help="comma-separated: throughput (the cases), memory (--big), twin "
                         "(compressed vs raw), process (whole mmid ingest vs generic)")
    ap.add_argument("--twin-seconds", type=float, default=2.0, help="twin recording length")
    ap.add_argument("--twin-scale", type=float, default=0.5,
                    help="D435i scale of the twins (1: colour 1920x1080, depth 1280x720)")
    ap.add_argument("--process-events", type=float, default=28e6,
                    help="events of the whole-process recordings (the paper's: 28M in 10.7 s)")
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        mode, bag, out, limit = args.child
        _child(mode, bag, out, int(limit))
        return
    scratch = Path(args.out or tempfile.mkdtemp(prefix="bench_ingest_"))
    scratch.mkdir(parents=True, exist_ok=True)
    sections = set(args.sections.split(","))
    print(f"# ingest benchmark, {platform.node()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}, python {platform.python_version()}, "
          f"best of {args.repeat}")
    cases = args.cases.split(",") if "throughput" in sections else []
    print()
    if cases:
        print_throughput_header()
    before: list[str] = []
    for case in cases:
        bag = scratch / (case + (".bag" if case.startswith("ros1") else ""))
        desc = write_case(bag, case, int(args.events))
        out = scratch / (case + "_out")
        ing = decode = gen = old = None
        for _ in range(args.repeat):  # interleaved, so a burst of other load hits all alike
            ing = _best(ing, run_child("ingest", bag, out))
            decode = _best(decode, run_child("decode", bag, out))
            gen = _best(gen, run_child("generic", bag, out, int(args.generic_events)))
            if args.before:
                shutil.rmtree(out, ignore_errors=True)
                old = _best(old, run_child("ingest", bag, out, src=args.before))
        if args.before:
            before.append(f"| {case} | {old['events'] / old['seconds'] / 1e6:.1f} "
                          f"({old['events'] / old['cpu_seconds'] / 1e6:.1f}) | {_bound(old):.1f} "
                          f"| {old['peak_rss'] / 2**20:.0f} |")
        r = {k: (v["events"] / v["seconds"] / 1e6, v["events"] / v["cpu_seconds"] / 1e6)
             for k, v in (("ingest", ing), ("decode", decode), ("generic", gen))}
        bound = _bound(ing)
        cell = {k: f"{w:.1f} ({c:.1f})" if k != "generic" else f"{w:.3f} ({c:.3f})"
                for k, (w, c) in r.items()}
        ratio_i = f"{r['ingest'][0] / r['generic'][0]:.0f}x ({r['ingest'][1] / r['generic'][1]:.0f}x)"
        print(f"| {case} | {desc['events']:,} | {desc['events_per_message']:,} | "
              f"{cell['ingest']} | {bound:.1f} | {cell['decode']} | {cell['generic']} | "
              f"{ratio_i} | {bound / r['generic'][1]:.0f}x | "
              f"{ing['peak_rss'] / 2**20:.0f} |", flush=True)
        shutil.rmtree(out, ignore_errors=True)
        _remove(bag)
    if before:
        print(f"\nThe same bags, ingest with mmid from {args.before}:\n")
        print("| case | ingest Mev/s | 2-core bound | peak RSS MiB |\n|---|---|---|---|")
        print("\n".join(before), flush=True)
    if args.big and "memory" in sections:
        bag = scratch / "big.bag"
        desc = write_case(bag, "ros1_dvs_50k", int(args.big), seed=1)
        size = bag.stat().st_size
        ing = run_child("ingest", bag, scratch / "big_out")
        print()
        print(f"Memory: ingest of a {desc['events']:,}-event ROS 1 recording "
              f"({size / 2**30:.2f} GiB bag): peak RSS {ing['peak_rss'] / 2**20:.0f} MiB, "
              f"{ing['events'] / ing['seconds'] / 1e6:.1f} Mev/s "
              f"({ing['events'] / ing['cpu_seconds'] / 1e6:.1f} per CPU-s, 2-core bound "
              f"{_bound(ing):.1f})")
        shutil.rmtree(scratch / "big_out", ignore_errors=True)
        _remove(bag)
    if "twin" in sections:
        twin_section(scratch, args.twin_seconds, args.twin_scale, args.repeat)
    if "process" in sections:
        process_section(scratch, int(args.process_events), int(args.generic_events), args.repeat)
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")
    if args.out is None:
        shutil.rmtree(scratch, ignore_errors=True)


def print_throughput_header() -> None:
    print("Rates in Mev per second of wall time, and in brackets per CPU-second of the process "
          "(all threads; much less sensitive to other load on a shared box). `2-core bound`: "
          "events / max(CPU-seconds of the reading/decoding thread, half the process's "
          "CPU-seconds), the wall rate on two otherwise idle cores if the reading thread and "
          "the two Parquet writer threads overlap fully.")
    print()
    print("| case | events | ev/msg | ingest Mev/s | ingest 2-core bound | decode Mev/s "
          "| generic Mev/s | ingest / generic | 2-core bound / generic (CPU) "
          "| ingest peak RSS MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|")


def _best(a: dict | None, b: dict) -> dict:
    return b if a is None or b["seconds"] < a["seconds"] else a


def _bound(res: dict) -> float:
    """Mev/s on two idle cores if reading/decoding and Parquet writing overlap fully: the
    reading thread is serial, the rest (row groups on two writer threads) spreads."""
    return res["events"] / max(res["main_cpu_seconds"], res["cpu_seconds"] / 2) / 1e6


def _remove(p: Path) -> None:
    if p.is_dir():
        shutil.rmtree(p)
    elif p.exists():
        p.unlink()


if __name__ == "__main__":
    main()
