"""Benchmark of mmid.synth: what a demo recording costs, and the numpy message paths.

Prints, in one run, side by side:
1. a default-config recording (demo scales) of ``--duration`` seconds: CPU seconds per part
   (D435i frames + truth depth, DAVIS events, EVK4 events, bag writing) and events per second;
2. dvs_msgs/EventArray bytes built with numpy against rosbags' serializer of Event objects,
   for 50k-event messages (ROS 1 and ROS 2), and evt3 encoding, in events per second.

    .venv/bin/python benchmarks/bench_synth.py [--duration 1.0]
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from mmid.formats.rosmsgs import typestore
from mmid.rig import load_rig
from mmid.synth import messages as msgs
from mmid.synth import recording as recmod
from mmid.synth.writer import write_bag

ROOT = Path(__file__).resolve().parents[1]


def cpu() -> float:
    return time.process_time()


def bench_recording(duration: float, fmt: str) -> dict:
    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    spec = {"id": "bench", "seed": 1, "environment": "corridor", "lighting": "bright",
            "bag_format": fmt, "duration_s": duration}
    # Warm the numba caches so compile time is not counted.
    recmod.make_arrays({**spec, "duration_s": 0.05,
                        "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.1,
                                  "evk4": 0.05}}, rig)
    parts: dict[str, float] = {}
    orig = recmod.simulate_events

    def timed_events(*a, **k):  # noqa: ANN002, ANN003, ANN202
        t = cpu()
        out = orig(*a, **k)
        parts[f"events {a[10]}"] = cpu() - t
        return out

    recmod.simulate_events = timed_events
    t0, w0 = cpu(), time.perf_counter()
    rec = recmod.make_arrays(spec, rig)
    total = cpu() - t0
    recmod.simulate_events = orig
    parts["frames, IMU, truth depth"] = total - sum(parts.values())
    with tempfile.TemporaryDirectory() as d:
        t = cpu()
        write_bag(rec, Path(d) / "bag")
        parts[f"bag ({fmt})"] = cpu() - t
    wall = time.perf_counter() - w0
    n_ev = {c: int(e.t.size) for c, e in rec.events.items()}
    return {"parts": parts, "events": n_ev, "wall": wall, "cams": rec.cameras}


def bench_messages(n: int = 50_000, reps: int = 3) -> list[tuple[str, float, float]]:
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(100_000_000, 100_050_000, n))
    x, y, p = rng.integers(0, 346, n), rng.integers(0, 260, n), rng.integers(0, 2, n)
    rows = []
    for ros2 in (False, True):
        store = typestore(ros2)
        best = np.inf
        for _ in range(reps):
            s = cpu()
            raw = msgs.event_array(ros2, int(t[-1]), "dvs", 0, 260, 346, t, x, y, p)
            best = min(best, cpu() - s)
        time_t, event = store.types["builtin_interfaces/msg/Time"], store.types["dvs_msgs/msg/Event"]
        s = cpu()
        events = [event(x=int(a), y=int(b), ts=time_t(sec=int(c) // 10**6,
                                                      nanosec=int(c) % 10**6 * 1000),
                        polarity=bool(d)) for a, b, c, d in zip(x, y, t, p, strict=True)]
        ref = store.types["dvs_msgs/msg/EventArray"](
            header=msgs._header(ros2, int(t[-1]), "dvs", 0), height=260, width=346, events=events)
        ref_raw = msgs.serialize(ros2, ref, "dvs_msgs/msg/EventArray")
        generic = cpu() - s
        assert ref_raw == raw
        rows.append((f"dvs EventArray {'ROS 2 CDR' if ros2 else 'ROS 1'} (50k events)",
                     n / best, n / generic))
    best = np.inf
    for _ in range(reps):
        s = cpu()
        msgs.evt3_encode(t, x, y, p)
        best = min(best, cpu() - s)
    s = cpu()
    msgs.evt3_decode_reference(msgs.evt3_encode(t[:5000], x[:5000], y[:5000], p[:5000]))
    slow = (cpu() - s) / 5000 * n
    rows.append(("evt3 encode (50k events) vs plain-Python reference decode", n / best, n / slow))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--format", default="ros1", choices=("ros1", "mcap", "db3"))
    args = ap.parse_args()
    r = bench_recording(args.duration, args.format)
    cams = r["cams"]
    print(f"## one default-config recording of {args.duration:g} s (corridor, bright, {args.format})")
    print("sizes: " + ", ".join(f"{k} {v.width}x{v.height}" for k, v in cams.items()))
    print("| part | CPU s | CPU s per recorded s |")
    print("|---|---|---|")
    for k, v in r["parts"].items():
        print(f"| {k} | {v:.2f} | {v / args.duration:.2f} |")
    tot = sum(r["parts"].values())
    print(f"| total | {tot:.2f} | {tot / args.duration:.2f} |")
    print(f"wall {r['wall']:.1f} s; events: {r['events']}; "
          f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    print()
    print("## event messages: numpy bytes vs rosbags serialize of Event objects")
    print("| message | numpy ev/s | generic ev/s | speed-up |")
    print("|---|---|---|---|")
    for name, fast, slow in bench_messages():
        print(f"| {name} | {fast:.3g} | {slow:.3g} | {fast / slow:.0f}x |")


if __name__ == "__main__":
    main()
