"""Throughput and peak memory of the event representations, side by side in one run.

    .venv/bin/python benchmarks/bench_render.py [--events N] [--scene S] [--stream]

For every representation: mmid (numba), a plain numpy version written here, and tonic where
tonic has an equivalent (frame, time surface, voxel grid). The voxel grid is also timed with
``threads=2`` (this machine's two cores; tonic's numpy code has one thread, and its figure
in that row is its own single-threaded one, timed again in the same turns). 10M events at 1280x720 over one
second by default, from sweeping edges (``--scene edges``) or uniform over the sensor
(``--scene uniform``, the worst case for caches). Each row's times come from one child
process that builds the events once (every implementation gets the same arrays), warms up
(numba compiles on a small slice, so compile time is not measured), then calls the
implementations in turns, five rounds, so that load changes on the shared machine hit them
alike; each figure is the median of the five. Both the wall-clock time and the CPU time of
the process are reported: on a box shared by many, the wall clock also counts the time other
processes held the core, the CPU time does not (every implementation here is
single-threaded). Peak memory comes from a fresh process per implementation: the growth of its
peak RSS over its RSS just before the call. ``--baseline FILE`` adds a column for another
version of ``mmid/represent.py`` (e.g. ``git show REV:src/mmid/represent.py > /tmp/x.py``),
timed in the same turns.
``--stream`` adds the whole render stage (``mmid.render.run_render``) on a synthetic event store
of the same events with 30 Hz depth samples: every representation of every window, in one
pass over the Parquet file, outputs included.

tonic is imported here only (never by mmid or its tests).
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

W, H = 1280, 720
SPAN_US = 1_000_000
ROWS = [  # (representation, implementations)
    ("acc", ["mmid", "numpy", "tonic"]),
    ("sae", ["mmid", "numpy", "tonic"]),
    ("behi", ["mmid", "numpy", "tonic"]),
    ("tencode", ["mmid", "numpy"]),
    ("voxel", ["mmid", "numpy", "tonic"]),
    ("voxel, 2 threads", ["mmid", "tonic"]),
    ("eros", ["mmid", "numpy"]),
    ("all six, one pass", ["mmid"]),
]
TONIC_WHAT = {"acc": "to_frame (1 bin)", "behi": "to_frame (1 bin)",
              "sae": "to_timesurface (1 surface)", "voxel": "to_voxel_grid",
              "voxel, 2 threads": "to_voxel_grid (1 thread: numpy has no other)"}
NUMPY_EROS_EVENTS = 100_000  # a Python loop per event: measured on a slice, rate reported


SCENE = "edges"  # set from --scene in main(); children inherit it on their command line
BASELINE = None  # --baseline FILE: another represent.py, timed as implementation "before"


def make_events(n: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """Time-sorted events, built in chunks so no large temporaries inflate the peak RSS.

    ``uniform``: every pixel alike (the worst case for caches). ``edges``: eight straight
    edges (four vertical, four horizontal) sweeping the sensor at different speeds, events
    within +-2 px of an edge, polarity from the direction of motion with 10 % flipped, which
    is closer to what a moving camera sees.
    """
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, SPAN_US, n)).astype(np.int64)
    x = np.empty(n, np.uint16)
    y = np.empty(n, np.uint16)
    p = np.empty(n, np.uint8)
    speed = np.array([0.7, -1.3, 2.1, -0.4, 1.1, -2.6, 0.5, 1.7])  # sensor extents per second
    start = rng.uniform(0, 1, 8)
    for a in range(0, n, 1_000_000):
        b = min(n, a + 1_000_000)
        m = b - a
        if SCENE == "uniform":
            x[a:b] = rng.integers(0, W, m)
            y[a:b] = rng.integers(0, H, m)
            p[a:b] = rng.integers(0, 2, m)
            continue
        e = rng.integers(0, 8, m)
        pos = (start[e] + speed[e] * t[a:b] / SPAN_US) % 1.0
        jitter = rng.integers(-2, 3, m)
        along = rng.uniform(0, 1, m)
        vertical = e < 4
        xv = np.where(vertical, pos * W + jitter, along * W)
        yv = np.where(vertical, along * H, pos * H + jitter)
        x[a:b] = np.clip(xv, 0, W - 1).astype(np.uint16)
        y[a:b] = np.clip(yv, 0, H - 1).astype(np.uint16)
        p[a:b] = (speed[e] > 0) ^ (rng.uniform(0, 1, m) < 0.1)
    return x, y, t, p


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def peak_rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


# ---------------------------------------------------------------------------------------------
# Plain numpy versions: the obvious vectorized code, same conventions as mmid.


def np_acc(x, y, t, p):
    s = np.bincount(y.astype(np.int64) * W + x, weights=2.0 * p - 1.0, minlength=W * H)
    return np.sign(s).astype(np.int8).reshape(H, W)


def _np_latest(x, y, t):
    idx = y.astype(np.int64) * W + x
    last = np.full(W * H, -1, np.int64)
    last[idx] = np.arange(idx.size)  # numpy: the last write of a repeated index wins
    return last


def np_sae(x, y, t, p):
    last = _np_latest(x, y, t)
    out = np.zeros(W * H, np.float32)
    hit = last >= 0
    out[hit] = (t[last[hit]] - 0) / SPAN_US
    return out.reshape(H, W)


def np_behi(x, y, t, p):
    out = np.zeros(W * H, np.uint8)
    out[y.astype(np.int64) * W + x] = 1
    return out.reshape(H, W)


def np_tencode(x, y, t, p):
    last = _np_latest(x, y, t)
    out = np.zeros((W * H, 3), np.uint8)
    hit = np.flatnonzero(last >= 0)
    j = last[hit]
    g = (510 * (SPAN_US - t[j]) + SPAN_US) // (2 * SPAN_US)
    on = p[j] != 0
    out[hit, 0] = np.where(on, 0, 255)
    out[hit, 1] = g
    out[hit, 2] = np.where(on, 255, 0)
    return out.reshape(H, W, 3)


def np_voxel(x, y, t, p, bins=5):
    ts = (bins - 1) * (t - t[0]).astype(np.float64) / max(int(t[-1] - t[0]), 1)
    ti = ts.astype(np.int64)
    dt = ts - ti
    pol = 2.0 * p - 1.0
    base = y.astype(np.int64) * W + x
    grid = np.bincount(ti * W * H + base, weights=pol * (1 - dt), minlength=bins * W * H)
    ok = ti + 1 < bins
    grid += np.bincount((ti[ok] + 1) * W * H + base[ok], weights=(pol * dt)[ok],
                        minlength=bins * W * H)
    return grid.astype(np.float32).reshape(bins, H, W)


def np_eros(x, y, k=7, pp=0.3):
    d = pp ** (1 / k)
    half = k // 2
    surf = np.zeros((H, W))
    for xi, yi in zip(x.tolist(), y.tolist(), strict=True):
        surf[max(yi - half, 0):yi + half + 1, max(xi - half, 0):xi + half + 1] *= d
        surf[yi, xi] = 255.0
    return np.rint(surf).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# One measurement (child process)


def prepare(impl: str, rep: str, events: tuple[np.ndarray, ...]):
    """A timed call of one implementation: returns (call() -> seconds, events per call)."""
    x, y, t, p = events
    n = t.size
    if impl in ("mmid", "before"):
        if impl == "mmid":
            from mmid import render as R
        else:
            import importlib

            # A module with a real name, so that numba can cache it.
            sys.path.insert(0, str(Path(BASELINE).resolve().parent))
            R = importlib.import_module(Path(BASELINE).stem)

        funcs = {"acc": R.accumulated_polarity, "sae": R.sae, "behi": R.behi,
                 "tencode": R.tencode, "voxel": R.voxel_grid}
        if rep == "eros":
            def run(xx, yy, tt, pp):
                s = R.ErosSurface(W, H)
                s.update(xx, yy)
                return s.frame()
        elif rep == "voxel, 2 threads":
            def run(xx, yy, tt, pp):
                return R.voxel_grid(xx, yy, tt, pp, W, H, 0, SPAN_US, threads=2)
        elif rep == "all six, one pass":
            def run(xx, yy, tt, pp):
                xs, ys, ts, ps = R.canonical_events(xx, yy, tt, pp, W, H)
                scratch = R.WindowScratch(W, H, R.REPRESENTATIONS)
                scratch.render(xs, ys, ts, ps, 0, SPAN_US)
                s = R.ErosSurface(W, H)
                s.update_checked(xs, ys)
                return s.frame()
        else:
            def run(xx, yy, tt, pp):
                return funcs[rep](xx, yy, tt, pp, W, H, 0, SPAN_US)
        run(x[:1000], y[:1000], t[:1000], p[:1000])  # compile / load the numba cache
        args = (x, y, t, p)
    elif impl == "numpy":
        if rep == "eros":
            n = NUMPY_EROS_EVENTS
            args = (x[:n], y[:n], None, None)

            def run(xx, yy, tt, pp):
                return np_eros(xx, yy)
        else:
            f = {"acc": np_acc, "sae": np_sae, "behi": np_behi, "tencode": np_tencode,
                 "voxel": np_voxel}[rep]
            args = (x, y, t, p)

            def run(xx, yy, tt, pp):
                return f(xx, yy, tt, pp)
    else:
        import tonic.functional as TF

        ev = np.empty(n, dtype=[("x", np.int16), ("y", np.int16), ("t", np.int64),
                                ("p", np.int8)])
        ev["x"], ev["y"], ev["t"], ev["p"] = x, y, t, p
        size = (W, H, 2)
        if rep in ("acc", "behi"):
            def tonic_run(e):
                return TF.to_frame_numpy(e, size, n_time_bins=1)
        elif rep == "sae":
            def tonic_run(e):
                return TF.to_timesurface_numpy(e, size, dt=SPAN_US, tau=SPAN_US / 4,
                                               include_incomplete=True)
        else:
            def tonic_run(e):
                return TF.to_voxel_grid_numpy(e, size, n_time_bins=5)

        def call() -> tuple[float, float]:
            fresh = ev.copy()  # tonic's voxel grid rewrites the caller's polarities in place
            t0, c0 = time.perf_counter(), time.process_time()
            tonic_run(fresh)
            return time.perf_counter() - t0, time.process_time() - c0
        return call, n

    def call() -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        run(*args)
        return time.perf_counter() - t0, time.process_time() - c0
    return call, n


def measure_memory(impl: str, rep: str, n: int) -> dict:
    """Peak RSS growth of one call, in a process of its own."""
    call, _ = prepare(impl, rep, make_events(n))
    rss0 = rss_bytes()
    call()
    return {"peak_mb": (peak_rss_bytes() - rss0) / 2**20}


def measure_times(rep: str, impls: list[str], n: int, rounds: int = 5) -> dict:
    """Median wall-clock and CPU time of each implementation over ``rounds`` calls, taken in
    turns so that a change in the shared machine's load hits all of them alike."""
    events = make_events(n)
    calls = {i: prepare(i, rep, events) for i in impls}
    wall: dict[str, list[float]] = {i: [] for i in impls}
    cpu: dict[str, list[float]] = {i: [] for i in impls}
    for _ in range(rounds):
        for i, (call, _) in calls.items():
            w, c = call()
            wall[i].append(w)
            cpu[i].append(c)
    return {i: {"seconds": float(np.median(wall[i])), "cpu_seconds": float(np.median(cpu[i])),
                "events": calls[i][1]} for i in impls}


def measure_stream(n: int) -> dict:
    """The whole render stage on a synthetic event store of the same events."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from mmid.render import EventStore, render_camera, run_render
    from mmid.render import render_options as _options

    x, y, t, p = make_events(n)
    with tempfile.TemporaryDirectory(prefix="bench_render_") as tmp:
        tmp = Path(tmp)
        ev = tmp / "ingest" / "events"
        ev.mkdir(parents=True)
        (tmp / "ingest" / "frames").mkdir()
        pq.write_table(pa.table({"t": t, "x": x, "y": y, "p": p}), ev / "evk4.parquet",
                       row_group_size=1_000_000, compression="zstd")
        step = 1000
        edges = step * np.arange(SPAN_US // step + 2)
        np.save(ev / "evk4.index.npy", np.searchsorted(t, edges).astype(np.int64))
        (ev / "evk4.json").write_text(json.dumps({
            "width": W, "height": H, "count": n, "t0_us": 0, "t1_us": int(t[-1]),
            "index_step_us": step}))
        depth_t = 33_333 * np.arange(1, 31, dtype=np.int64)  # 30 Hz: 30 windows of 33 ms
        pq.write_table(pa.table({"index": np.arange(depth_t.size), "t": depth_t,
                                 "t_record": depth_t}),
                       tmp / "ingest" / "frames" / "d435i_depth.parquet")
        (tmp / "sync.json").write_text(json.dumps({"reference": "d435i", "clocks": {
            "d435i": {"offset_us": 0, "drift": 0.0},
            "evk4": {"offset_us": 0, "drift": 0.0}}}))
        del x, y, t, p
        # Warm the numba cache on a tiny run, then time the real one.
        # (no aligned arrays: the sample files hold the representations only)
        run_render(tmp / "ingest", tmp / "sync.json", None, tmp / "warm", tmp / "qa_warm",
                   {"preview_sample": 0, "window_us": 10}, ["evk4"])
        rss0 = rss_bytes()
        t0 = time.perf_counter()
        run_render(tmp / "ingest", tmp / "sync.json", None, tmp / "render", tmp / "qa", {},
                   ["evk4"])
        dt = time.perf_counter() - t0
        out_mb = sum(f.stat().st_size for f in (tmp / "render" / "evk4").iterdir()) / 2**20
        # The streaming pass alone (rendering only: no files, meta or preview figure).
        opts = _options({})
        t1 = time.perf_counter()
        render_camera(EventStore(tmp / "ingest", "evk4"), depth_t, 33_333,
                      lambda i, frames: None, opts)
        dt_pass = time.perf_counter() - t1
        return {"events": n, "seconds": dt, "pass_seconds": dt_pass,
                "peak_mb": (peak_rss_bytes() - rss0) / 2**20, "samples": int(depth_t.size),
                "output_mb": out_mb}


# ---------------------------------------------------------------------------------------------
# The parent: every measurement in its own process, one table


def child(args: list[str]) -> dict:
    r = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"child {args} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def ratio(res: dict, other: str) -> str:
    """How many times faster mmid is than ``other``: wall clock / CPU time."""
    if other not in res:
        return "-"
    m, o = res["mmid"], res[other]
    return f"{o['seconds'] / m['seconds']:.1f}x / {o['cpu_seconds'] / m['cpu_seconds']:.1f}x"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=10_000_000)
    ap.add_argument("--stream", action="store_true", help="also time the whole render stage")
    ap.add_argument("--scene", choices=["edges", "uniform"], default="edges",
                    help="where the events fall (see make_events)")
    ap.add_argument("--baseline", metavar="FILE",
                    help="another mmid/represent.py to time beside the current one")
    ap.add_argument("--child-mem", nargs=2, metavar=("IMPL", "REPR"), help=argparse.SUPPRESS)
    ap.add_argument("--child-time", nargs="+", metavar="REPR IMPL", help=argparse.SUPPRESS)
    ap.add_argument("--child-stream", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    global SCENE, BASELINE
    SCENE = a.scene
    BASELINE = a.baseline
    if a.child_mem:
        print(json.dumps(measure_memory(a.child_mem[0], a.child_mem[1], a.events)))
        return
    if a.child_time:
        print(json.dumps(measure_times(a.child_time[0], a.child_time[1:], a.events)))
        return
    if a.child_stream:
        print(json.dumps(measure_stream(a.events)))
        return
    load = " / ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"# bench_render: {a.events:,} events, {W}x{H}, scene {a.scene!r}, {SPAN_US} us; "
          f"{os.cpu_count()} CPUs, load average {load} at start\n")
    cols = ["mmid", *(["before"] if a.baseline else []), "numpy", "tonic"]
    print("Mev/s as wall clock / CPU time (medians of 5 turns); peak MB = RSS growth\n")
    print("| representation | " + " | ".join(f"{c} Mev/s | {c} peak MB" if c != "before"
                                           else "before Mev/s" for c in cols)
          + " | mmid / tonic | mmid / before |")
    print("|---" * (2 * len(cols) + 3 - (1 if a.baseline else 0)) + "|")
    for rep, impls in ROWS:
        common = ["--events", str(a.events), "--scene", a.scene,
                  *(["--baseline", a.baseline] if a.baseline else [])]
        with_before = a.baseline and "threads" not in rep  # the old code had one thread
        timed = [*impls[:1], *(["before"] if with_before else []), *impls[1:]]
        res = child([*common, "--child-time", rep, *timed])
        for i in impls:
            res[i].update(child([*common, "--child-mem", i, rep]))
        cells = [rep]
        for i in cols:
            if i in res:
                r = res[i]
                note = f" ({r['events']:,} ev)" if r["events"] != a.events else ""
                cells.append(f"{r['events'] / r['seconds'] / 1e6:.1f} / "
                             f"{r['events'] / r['cpu_seconds'] / 1e6:.1f}{note}")
                if i != "before":
                    cells.append(f"{max(r['peak_mb'], 0.0):.0f}")
            else:
                cells += ["-"] if i == "before" else ["-", "-"]
        cells.append(ratio(res, "tonic") + (f" ({TONIC_WHAT[rep]})" if "tonic" in res else ""))
        cells.append(ratio(res, "before"))
        print("| " + " | ".join(cells) + " |", flush=True)
    if a.stream:
        r = child(["--events", str(a.events), "--scene", a.scene, "--child-stream"])
        print(f"\nrender stage (run_render, all six, {r['samples']} windows of 33 ms, Parquet "
              f"in, .npz sample files out): {r['events'] / r['seconds'] / 1e6:.1f} Mev/s, "
              f"{r['seconds']:.2f} s with the preview figure; the streaming pass alone "
              f"{r['events'] / r['pass_seconds'] / 1e6:.1f} Mev/s, {r['pass_seconds']:.2f} s; "
              f"peak RSS growth {r['peak_mb']:.0f} MB; output {r['output_mb']:.0f} MB")


    load = " / ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"\nload average {load} at the end")


if __name__ == "__main__":
    main()
