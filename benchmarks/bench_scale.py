"""Scale benchmark: one synthetic recording at the real rig's rates, at two lengths.

Runs every stage through its entry point (synth, ingest, sync, calibrate, reproject, render,
export) in a fresh process each, so each stage's peak memory (max RSS) is its own, and prints
per stage the wall time and peak memory at both lengths, end-to-end events/s and depth
frames/s, and the projected time of the dataset paper's full release on this machine.

    .venv/bin/python benchmarks/bench_scale.py --lengths 2 4 --out /tmp/mmid-bench

By default every sensor is rendered at its native resolution (EVK4 1280x720, D435i 1920x1080
colour and 1280x720 depth, DAVIS 346x260) with per-camera thresholds that give the rig's real
event rates: about 7 min of synthesis and 16 GB under ``--out`` for the two default lengths
(``--reuse`` keeps the bags for a re-run of the stages, ~2 min). To compare code versions on
those bags, ``compare_scale.py`` runs every stage for each version in turn.

The projection fits, per stage, time = fixed + slope * seconds of recording from the two
lengths (so per-recording overheads are not scaled up) and applies it to the paper's release:
50 recordings, 15.98K depth frames at 30 Hz (532.7 s), 1.697B events. Event-driven stages'
slopes are corrected by (real event rate / measured event rate). The synthesis itself is not
part of a release build (raw bags are given) and is left out of the projection.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import resource
import shutil
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_EVK4_EPS = 2.65e6
TARGET_DAVIS_EPS = 0.53e6
FULL = {"recordings": 50, "depth_frames": 15_980, "events": 282.88e6 + 1.414e9}
FULL_SECONDS = FULL["depth_frames"] / 30.0
EVENT_STAGES = ("ingest", "sync", "render", "export")
STAGES = ("synth", "ingest", "sync", "calibrate", "reproject", "render", "export")


def _stage(name: str, d: str, spec: dict, config: dict) -> None:
    """Run one stage (in a child process)."""
    from mmid.runtime import limit_threads, setup_logging

    setup_logging(Path(d) / "logs" / f"{name}.log")
    limit_threads(1)  # as the workflow's single-threaded rules run
    d = Path(d)
    rig = ROOT / "calibration" / "rig.yaml"
    rec = spec["id"]
    w = d / "work" / rec
    cams = config["cameras"]
    if name == "synth":
        from mmid.synth import run_synth
        run_synth(spec, rig, d / "bag", d / "truth.npz", d / "truth.json")
    elif name == "ingest":
        from mmid.ingest.pipeline import run_ingest
        opts = dict(config["ingest"])
        opts["required_streams"] = sorted(set(cams) | {"d435i_color", "d435i_depth",
                                                       "d435i_imu"})
        run_ingest(d / "bag", w / "ingest", opts)
    elif name == "sync":
        from mmid.sync import run_sync
        # Short benchmark recordings can lack the motion sync needs; the synthetic truth's
        # offsets stand in as manual offsets then (the estimation still runs and is timed).
        truth = json.loads((d / "truth.json").read_text())["clocks"]
        run_sync(w / "ingest", w / "sync.json", w / "qa" / "sync.png", config["sync"],
                 {c: round(truth[c]["offset_us"]) for c in ("davis", "evk4")})
    elif name == "calibrate":
        from mmid.calibrate import run_calibrate
        run_calibrate([w / "ingest"], [w / "sync.json"], rig,
                      d / "work" / "calib" / rec / "calibration.json",
                      d / "work" / "calib" / rec, config["calibrate"], cams)
    elif name == "reproject":
        from mmid.reproject import run_reproject
        run_reproject(w / "ingest", w / "sync.json",
                      d / "work" / "calib" / rec / "calibration.json", w / "aligned",
                      w / "qa" / "valid_density.png", config["reproject"], cams)
    elif name == "render":
        from mmid.render import run_render
        run_render(w / "ingest", w / "sync.json", w / "aligned", w / "render", w / "qa",
                   config["render"], cams, config["export"])
    elif name == "export":
        from mmid.export import export_recording
        export_recording(rec, {"id": rec, "source": "synth:ros1", "environment": "corridor",
                               "lighting": "bright"}, w / "ingest", w / "sync.json",
                         d / "work" / "calib" / rec / "calibration.json", w / "aligned",
                         w / "render", d / "bag", w / "export", config["export"], cams)


def _child(name: str, d: str, spec: dict, config: dict, q) -> None:
    t0 = time.perf_counter()
    try:
        _stage(name, d, spec, config)
        err = None
    except Exception as exc:  # report, the parent prints it
        err = f"{type(exc).__name__}: {exc}"
    ru = resource.getrusage(resource.RUSAGE_SELF)
    q.put((time.perf_counter() - t0, ru.ru_maxrss / 1024, ru.ru_utime + ru.ru_stime, err))


def run_stage(name: str, d: Path, spec: dict, config: dict) -> tuple[float, float, float]:
    """(wall s, peak RSS MB, CPU s) of one stage in a fresh process (CPU includes imports)."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_child, args=(name, str(d), spec, config, q))
    p.start()
    wall, rss_mb, cpu, err = q.get()
    p.join()
    if err:
        raise SystemExit(f"stage {name} failed ({d}): {err}")
    return wall, rss_mb, cpu


def counts(d: Path, rec: str) -> dict:
    from mmid.formats.frame_rows import open_frames
    from mmid.formats.ingest_layout import IngestLayout

    ing = d / "work" / rec / "ingest"
    ev = {c: json.loads((ing / "events" / f"{c}.json").read_text())["count"]
          for c in ("davis", "evk4") if (ing / "events" / f"{c}.json").exists()}
    with open_frames(IngestLayout(ing), "d435i_depth") as rows:
        depth = rows.shape[0]
    return {"events": ev, "depth_frames": int(depth)}


def sample_load_ms(d: Path, rec: str, camera: str) -> dict:
    """Median time to load one sample (all members) from the built release, in ms, with
    mmid.dataset and with numpy.load; and the median sample file's size in MB."""
    import numpy as np

    from mmid.dataset import open_release
    from mmid.export import publish_recording
    from mmid.release import build_release

    rel = d / "release"
    if rel.exists():
        shutil.rmtree(rel)
    publish_recording(d / "work" / rec / "export", rel / "recordings" / rec)
    build_release("bench", {rec: {"id": rec, "environment": "corridor", "split": "train"}},
                  rel / "recordings", rel, {}, {})
    r = open_release(rel)
    index = r.sample_index(rec, camera)
    n = len(index["sample"])
    times, np_times, sizes = [], [], []
    for i in range(0, n, max(1, n // 20)):
        t0 = time.perf_counter()
        r.sample(rec, camera, i)
        times.append((time.perf_counter() - t0) * 1000)
        path = rel / "recordings" / rec / str(index["file"][i])
        t0 = time.perf_counter()
        with np.load(path) as z:
            for k in z.files:
                z[k]
        np_times.append((time.perf_counter() - t0) * 1000)
        sizes.append(path.stat().st_size / 1e6)
    return {"ms": statistics.median(times), "np_ms": statistics.median(np_times),
            "mb": statistics.median(sizes)}


def full_res_sample_ms(d: Path, n: int = 15) -> dict:
    """Write and load one sample at the cameras' native resolutions (all members), in ms.

    The scale runs use reduced resolutions to keep the synthesis affordable; this measures
    the dense per-sample cost of export and loading where it matters, at 1280x720 / 346x260.
    """
    import numpy as np

    from mmid.dataset import read_npz
    from mmid.formats.npz import npz_bytes

    out = {}
    for cam, (w, h) in {"evk4": (1280, 720), "davis": (346, 260)}.items():
        rng = np.random.default_rng(0)
        arrays = {"depth": rng.random((h, w), dtype=np.float32),
                  "rgb": rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
                  "acc": rng.integers(-1, 2, (h, w)).astype(np.int8),
                  "sae": rng.random((h, w), dtype=np.float32),
                  "behi": rng.integers(0, 2, (h, w), dtype=np.uint8),
                  "tencode": rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
                  "eros": rng.integers(0, 255, (h, w), dtype=np.uint8),
                  "voxel": rng.random((5, h, w), dtype=np.float32)}
        path = d / f"full_{cam}.npz"
        wt, lt, nt = [], [], []
        for _ in range(n):
            t0 = time.perf_counter()
            path.write_bytes(npz_bytes(arrays))
            wt.append((time.perf_counter() - t0) * 1000)
            t0 = time.perf_counter()
            read_npz(path)
            lt.append((time.perf_counter() - t0) * 1000)
            t0 = time.perf_counter()
            with np.load(path) as z:
                for k in z.files:
                    z[k]
            nt.append((time.perf_counter() - t0) * 1000)
        out[cam] = {"write_ms": statistics.median(wt), "load_ms": statistics.median(lt),
                    "np_load_ms": statistics.median(nt), "mb": path.stat().st_size / 2**20}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lengths", type=float, nargs=2, default=[2.0, 4.0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/mmid-bench"))
    ap.add_argument("--evk4-scale", type=float, default=1.0,
                    help="EVK4 render scale (1: its native 1280x720)")
    ap.add_argument("--depth-scale", type=float, default=1.0,
                    help="D435i colour and depth render scale (1: 1920x1080 and 1280x720)")
    ap.add_argument("--background-hz", type=float, default=None,
                    help="background events per pixel per second (default: 0.2 with the "
                         "camera thresholds, else chosen to reach the EVK4's real event rate)")
    # At the native resolutions the synthetic corridor gives the EVK4 about 8M motion events/s
    # at the common threshold 0.3; these biases bring both cameras to the rig's real rates
    # (2.65M and 0.53M events/s, measured on seed 1: 0.6 gives 1.3M, 0.3 gives 7.9M).
    ap.add_argument("--evk4-threshold", type=float, default=0.5,
                    help="EVK4 mean contrast threshold (0: the synth's common threshold)")
    ap.add_argument("--davis-threshold", type=float, default=0.27,
                    help="DAVIS mean contrast threshold (0: the synth's common threshold)")
    ap.add_argument("--results", type=Path, default=None, help="write the markdown table here")
    ap.add_argument("--sessions", type=int, default=5,
                    help="rig sessions assumed for the projection's second figure")
    ap.add_argument("--dtypes", nargs="*", default=[], metavar="MEMBER=DTYPE",
                    help="export.dtypes for the sample files, e.g. voxel=float16")
    ap.add_argument("--deflate", nargs="*", default=None, metavar="MEMBER",
                    help="export.deflate for the sample files (no names: every member stored)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="runs of every pipeline stage; the median wall and CPU are reported")
    ap.add_argument("--reuse", action="store_true",
                    help="keep an existing synthetic bag of the same length (synth not timed)")
    ap.add_argument("--samples-only", action="store_true",
                    help="only the native-resolution sample write/load measurement (dense "
                         "random members, all stored: the storage floor, not the default layout)")
    args = ap.parse_args(argv)
    if args.samples_only:
        args.out.mkdir(parents=True, exist_ok=True)
        for cam, r in full_res_sample_ms(args.out).items():
            print(f"{cam}: one sample {r['mb']:.1f} MB, write {r['write_ms']:.1f} ms, "
                  f"load {r['load_ms']:.1f} ms with mmid.dataset, {r['np_load_ms']:.1f} ms "
                  "with numpy.load (medians)")
        return 0
    sys.path.insert(0, str(ROOT / "src"))
    from mmid.config import load_config

    config = load_config(ROOT / "config.yaml")
    for item in args.dtypes:
        name, _, dtype = item.partition("=")
        config["export"]["dtypes"][name] = dtype
    if args.deflate is not None:
        config["export"]["deflate"] = args.deflate
    evk4_px = 1280 * 720 * args.evk4_scale ** 2
    thresholds = {"evk4": args.evk4_threshold or None, "davis": args.davis_threshold or None}
    if args.background_hz is not None:
        bg = args.background_hz
    elif thresholds["evk4"]:
        bg = 0.2
    else:
        bg = 0.8 * TARGET_EVK4_EPS / evk4_px
    runs = []
    for length in args.lengths:
        d = args.out / f"len_{length:g}"
        reuse = args.reuse and (d / "truth.json").exists()
        if d.exists() and not reuse:
            shutil.rmtree(d)
        d.mkdir(parents=True, exist_ok=True)
        synth = json.loads(json.dumps(config["synth"]))
        synth["duration_s"] = length
        synth["scale"].update(evk4=args.evk4_scale, d435i_depth=args.depth_scale,
                              d435i_color=args.depth_scale)
        synth["lighting_presets"]["bright"]["background_rate_hz"] = bg
        synth.setdefault("events", {})["camera_thresholds"] = thresholds
        spec = {**synth, "id": "bench", "seed": 1, "environment": "corridor",
                "lighting": "bright", "source": "synth:ros1"}
        row = {"length_s": length, "stages": {}}
        for name in STAGES:
            if name == "synth" and reuse:
                row["stages"][name] = {"wall_s": float("nan"), "peak_mb": float("nan"),
                                       "cpu_s": float("nan")}
                continue
            times = []
            for _ in range(1 if name == "synth" else args.repeat):
                if name != "synth" and (d / "work").exists() and name == "ingest":
                    shutil.rmtree(d / "work")
                times.append(run_stage(name, d, spec, config))
                wall, rss, cpu = times[-1]
                print(f"  {length:g} s  {name:<10} {wall:8.1f} s  {rss:8.0f} MB  "
                      f"{cpu:8.1f} CPU s", flush=True)
            # medians of the repeats: one run's figures move with the page cache's state
            row["stages"][name] = {"wall_s": statistics.median(t[0] for t in times),
                                   "peak_mb": max(t[1] for t in times),
                                   "cpu_s": statistics.median(t[2] for t in times)}
            if name == "ingest":
                row.update(counts(d, "bench"))
        row["sample_load_ms"] = {c: sample_load_ms(d, "bench", c) for c in config["cameras"]}
        runs.append(row)
    (args.out / "runs.json").write_text(json.dumps(runs, indent=1))
    report = summarize(runs, args, bg)
    print(report)
    if args.results:
        args.results.write_text(report)
    return 0


def _projection(ta: float, tb: float, la: float, lb: float, scale_slope: float) -> float:
    """Seconds for the full release from two lengths: time = fixed + slope * length."""
    slope = max((tb - ta) / (lb - la), 0.0)
    fixed = max(ta - slope * la, 0.0)
    return fixed * FULL["recordings"] + slope * scale_slope * FULL_SECONDS


def summarize(runs: list[dict], args: argparse.Namespace, background_hz: float) -> str:
    a, b = runs
    la, lb = a["length_s"], b["length_s"]
    ev_rate = sum(b["events"].values()) / lb
    lines = ["| stage | " + f"{la:g} s: wall | CPU | peak MB | {lb:g} s: wall | CPU | peak MB | "
             "projected: wall | CPU |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    proj = {}
    pipeline = [s for s in STAGES if s != "synth"]
    for s in STAGES:
        sa, sb = a["stages"][s], b["stages"][s]
        rate = (FULL["events"] / FULL_SECONDS) / ev_rate if s in EVENT_STAGES else 1.0
        proj[s] = {k: _projection(sa[k], sb[k], la, lb, rate) for k in ("wall_s", "cpu_s")}
        cells = ("(not part of a build) | |" if s == "synth" else
                 f"{proj[s]['wall_s'] / 60:.1f} min | {proj[s]['cpu_s'] / 60:.1f} min |")
        lines.append(f"| {s} | {sa['wall_s']:.1f} s | {sa['cpu_s']:.1f} s | {sa['peak_mb']:.0f} | "
                     f"{sb['wall_s']:.1f} s | {sb['cpu_s']:.1f} s | {sb['peak_mb']:.0f} | {cells}")

    def total(key: str, sessions: int) -> float:
        calib = proj["calibrate"][key] * (1 - sessions / FULL["recordings"])
        return (sum(proj[s][key] for s in pipeline) - calib) / 60

    def two_jobs(sessions: int) -> float:
        # snakemake --cores 2 runs two recordings' single-threaded jobs at once: the build
        # takes the CPU time over two cores, and never less than half the one-at-a-time wall
        return max(total("cpu_s", sessions) / 2, total("wall_s", sessions) / 2)

    n, k = FULL["recordings"], args.sessions
    e2e = sum(b["stages"][s]["wall_s"] for s in pipeline)
    peak = max(b["stages"][s]["peak_mb"] for s in pipeline)
    lines += [
        "",
        f"- recording rates measured ({lb:g} s run): "
        + ", ".join(f"{c} {m / lb / 1e6:.2f} M events/s" for c, m in b["events"].items())
        + f" (targets: evk4 {TARGET_EVK4_EPS / 1e6:.2f}, davis {TARGET_DAVIS_EPS / 1e6:.2f}); "
        f"{b['depth_frames'] / lb:.1f} depth frames/s; event stages' slopes scaled by "
        f"{(FULL['events'] / FULL_SECONDS) / ev_rate:.2f} (the paper's rate / this one)",
        f"- end to end (ingest..export, {lb:g} s run): {e2e:.1f} s = "
        f"{sum(b['events'].values()) / e2e / 1e6:.2f} M events/s, "
        f"{b['depth_frames'] / e2e:.1f} depth frames/s",
        f"- peak memory of any pipeline stage: {peak:.0f} MB (at {la:g} s: "
        f"{max(a['stages'][s]['peak_mb'] for s in pipeline):.0f} MB; the synthesis is "
        "not part of a build)",
        f"- projected full release (50 recordings, 1.697B events, 15.98K depth frames), "
        f"without the baseline, one job at a time: {total('wall_s', n):.1f} min "
        f"({total('wall_s', k):.1f} min with the recordings in {k} rig sessions, "
        "sequences.tsv rig_session: one calibration per session); CPU "
        f"{total('cpu_s', n):.1f} min ({total('cpu_s', k):.1f})",
        f"- on 2 cores (`--cores 2`, two recordings' jobs at once): **{two_jobs(n):.1f} min** "
        f"(**{two_jobs(k):.1f} min** in {k} rig sessions); target <= 30 min, peak memory "
        f"of two jobs <= {2 * peak / 1024:.1f} GiB (target 4 GiB)",
        "- one sample (all members) loads in "
        + ", ".join(f"{c} {r['ms']:.1f} ms ({r['np_ms']:.1f} ms with numpy.load; "
                    f"{r['mb']:.1f} MB a file)" for c, r in b["sample_load_ms"].items())
        + " (median, page cache warm; target well under 50 ms)",
        f"- settings: EVK4 scale {args.evk4_scale}, D435i scale {args.depth_scale}, "
        f"DAVIS native 346x260; thresholds evk4 {args.evk4_threshold or 'common'}, davis "
        f"{args.davis_threshold or 'common'}; background {background_hz:g} events/px/s; "
        f"every stage run {args.repeat} time(s), medians; sample dtypes "
        f"{dict(i.partition('=')[::2] for i in args.dtypes) or 'as configured'}; deflated "
        f"members {'as configured' if args.deflate is None else args.deflate}",
    ]
    return "\n".join(lines) + "\n"

if __name__ == "__main__":
    sys.exit(main())
