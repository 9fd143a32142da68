"""Clock-sync accuracy over seeds on the generator of tests/sync/test_sync_accuracy.py, and runtime.

    .venv/bin/python benchmarks/bench_sync.py [--seeds 10] [--synth] [--synth-evk4 S
        [--environments corridor,classroom,office] [--scale tiny|demo]]
        [--demo ROOT [--views] [--sheet SHEET]]
        [--demo ROOT --built]
        [--session N [--members 5] [--seconds 10.7] [--session-clock restart|continuous]]

With ``--synth``: the DAVIS mapping on the IMU streams of mmid.synth recordings (the synth's
own trajectory, IMU model and clock draws, and record times drawn by its writer's model;
tests/sync/test_sync_synth_accuracy.py) over seeds 1..N and recording lengths, the windows'
drift alone and joined with the record times'. With ``--synth-evk4 S``: both mappings on
whole ``make_arrays`` recordings of S seconds (rendered events; at tiny scales about half a
CPU second per recorded second), both ways, one row per environment, seed 1..N and way.

With ``--demo ROOT``: the synthetic rows of ROOT/sequences.tsv as a build under ROOT left
them (their ingest directories, from real bags with record times, and the EVK4's messages'
``events/evk4.packets.parquet``), against truth.json. With ``--views`` as well: the EVK4 by
``run_sync`` (the rig's rig.yaml given) with every event and with the view both cameras share
(``sync.event_rate_view``), its error and its windows' spread side by side. ``--sheet`` names
a sheet other than ROOT/sequences.tsv.

With ``--session N``: N rig sessions of ``--members`` recordings each (one ``rig_session``, so
the synth's shared crystals), the DAVIS on their IMU streams, every recording's own mapping
against its session's (``mmid.sync.pool_session``), both against truth. With ``--demo ROOT
--built``: the rows as built, ``sync_measured.json`` (each alone) against ``sync.json`` (its
session's).

Prints markdown tables: the error against the truth at the recording's start, middle and end,
anywhere in it, and of the drift.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sync"))
from helpers.sync_recordings import make_recording, max_error_us, mid_error_us  # noqa: E402
from test_sync_synth_accuracy import errors_us, synth_imu_pair, synth_imus  # noqa: E402

from mmid.rig import load_rig  # noqa: E402
from mmid.sync import ClockMap, Imu, synchronize  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _with_records(rec, spec: dict) -> tuple[Imu, Imu]:
    """The reference and DAVIS IMUs of a make_arrays recording with record times drawn by the
    writer's model (what ``mmid synth`` writes into the bag, from a generator of its own)."""
    from mmid.synth.clocks import record_times_ns

    rng = np.random.default_rng(np.random.SeedSequence(spec["seed"]).spawn(14)[13])
    lat, host = rec.spec["latency_us"], int(rec.spec["clocks"]["host_offset_us"])
    out = []
    for name, latency in (("d435i_imu", lat["d435i_imu"]), ("davis_imu", lat["davis"])):
        im = rec.imu[name]
        t_rec = record_times_ns(rng, im.samples.t_ref_us, host, float(latency),
                                float(lat["jitter"])) // 1000
        out.append(Imu(im.t.astype(float), im.samples.gyro, t_rec.astype(float)))
    return out[0], out[1]


def _ends(e: dict) -> str:
    return f"{e['start']:+.0f} / {e['mid']:+.0f} / {e['end']:+.0f}"


def synth_table(seeds: int) -> None:
    """DAVIS on the synth's IMU streams: the windows alone and joined with the record times."""
    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    print("| length | drift from | seeds ok | err at start, max (us) | err at end, max (us) "
          "| err anywhere max / rms (us) | drift err max / rms (ppm) "
          "| stated drift stderr, median (ppm) | max drift err / stated |")
    print("|---|---|---|---|---|---|---|---|---|")
    for dur in (5.0, 10.7, 20.0, 40.0):
        for records in (False, True):
            rows, stated, ok = [], [], 0
            for seed in range(1, seeds + 1):
                imus, clocks, span = synth_imus({"id": "b", "seed": seed, "duration_s": dur},
                                                rig)
                res = synchronize(*synth_imu_pair(imus), None, None,
                                  {"record_time_drift": records})
                entry = res.doc["clocks"]["davis"]
                ok += not [f for f in res.failures if f.clock == "davis"]
                rows.append(errors_us(entry, clocks["davis"], span))
                stated.append(entry["evidence"]["drift_stderr_ppm"])
            col = {k: np.array([r[k] for r in rows]) for k in rows[0]}
            st = np.array(stated)
            print(f"| {dur:g} s | {'windows + record times' if records else 'windows'} "
                  f"| {ok}/{seeds} | {np.abs(col['start']).max():.0f} "
                  f"| {np.abs(col['end']).max():.0f} | {col['anywhere'].max():.0f} / "
                  f"{np.sqrt((col['anywhere'] ** 2).mean()):.0f} | "
                  f"{np.abs(col['drift_ppm']).max():.1f} / "
                  f"{np.sqrt((col['drift_ppm'] ** 2).mean()):.1f} | {np.median(st):.1f} | "
                  f"{np.abs(col['drift_ppm'] / st).max():.1f} |", flush=True)


def synth_evk4_rows(seeds: int, duration_s: float, speed_mps: float,
                    environments: list[str], scale: str) -> None:
    from test_sync_synth_accuracy import TINY

    from mmid.sync import EventStream
    from mmid.synth import make_arrays

    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    print("| environment | seed | drift from | DAVIS start / mid / end (us) | DAVIS drift err "
          "(ppm) | EVK4 start / mid / end (us) | EVK4 drift err, stated (ppm) "
          "| event-rate route, gyro route (ppm, err +/- stated) | routes (sigma) "
          "| sync CPU (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for env in environments:
        for seed in range(1, seeds + 1):
            spec = {"id": "b", "seed": seed, "duration_s": duration_s, "environment": env,
                    "render_rate_hz": 200.0 if scale == "tiny" else 400.0,
                    "trajectory": {"speed_mps": speed_mps, "yaw_rate_peak": 1.5,
                                   "pitch_rate_peak": 0.6}}
            if scale == "tiny":
                spec["scale"] = TINY
            rec = make_arrays(spec, rig)
            ref, dav = _with_records(rec, spec)
            span = (float(rec.t0_us), float(rec.t1_us))
            for records in (False, True):
                t = time.process_time()
                res = synchronize(ref, dav, EventStream.from_array(rec.events["davis"].t),
                                  EventStream.from_array(rec.events["evk4"].t),
                                  {"record_time_drift": records})
                cpu = time.process_time() - t
                d = errors_us(res.doc["clocks"]["davis"], rec.clocks["davis"], span)
                e = res.doc["clocks"]["evk4"]
                k = errors_us(e, rec.clocks["evk4"], span)
                ev, true_ppm = e["evidence"], rec.clocks["evk4"].drift * 1e6
                g = ev.get("gyro_drift_route", {})
                print(f"| {env} | {seed}{' (refused)' if res.failures else ''} "
                      f"| {'windows + record times' if records else 'windows'} "
                      f"| {_ends(d)} | {d['drift_ppm']:+.1f} | {_ends(k)} "
                      f"| {k['drift_ppm']:+.1f}, {ev.get('drift_stderr_ppm')} "
                      f"| {ev.get('drift_windows_ppm', float('nan')) - true_ppm:+.1f} +/- "
                      f"{ev.get('drift_windows_stderr_ppm')}, "
                      f"{g.get('drift_fit_ppm', float('nan')) - true_ppm:+.1f} +/- "
                      f"{g.get('drift_fit_stderr_ppm')}"
                      f"{'' if g.get('used_for_drift') else ' (unused)'} "
                      f"| {ev.get('drift_routes_sigma')} | {cpu:.2f} |", flush=True)


def demo_rows(root: Path, recs: list[str]) -> None:
    """The demo rows as built (``root``/work/{rec}/ingest from the bags ``mmid synth`` wrote,
    with their record times), against ``root``/data/synthetic/{rec}/truth.json, both ways."""
    import json

    from mmid.config import load_config
    from mmid.formats.ingest_layout import IngestLayout
    from mmid.sync import EventStream, read_imu

    opts = load_config({})["sync"]
    print("| row | drift from | DAVIS start / mid / end (us) | DAVIS anywhere (us) "
          "| DAVIS drift err (ppm) | EVK4 start / mid / end (us) | EVK4 anywhere (us) "
          "| EVK4 drift err (ppm) |")
    print("|---|---|---|---|---|---|---|---|")
    for rec in recs:
        lay = IngestLayout(root / "work" / rec / "ingest")
        truth = json.loads((root / "data" / "synthetic" / rec / "truth.json").read_text())
        true = {k: ClockMap(v["offset_us"], v["drift"]) for k, v in truth["clocks"].items()}
        ref, dav = read_imu(lay.imu("d435i_imu")), read_imu(lay.imu("davis_imu"))
        span = (float(ref.t[0]), float(ref.t[-1]))
        for records in (False, True):
            evk4 = EventStream.from_parquet(lay.events("evk4")).with_packets(
                lay.event_packets("evk4"))
            res = synchronize(ref, dav, EventStream.from_parquet(lay.events("davis")), evk4,
                              {**opts, "record_time_drift": records})
            d, k = (errors_us(res.doc["clocks"][c], true[c], span) for c in ("davis", "evk4"))
            print(f"| {rec}{' (refused)' if res.failures else ''} "
                  f"| {'windows + record times' if records else 'windows'} | {_ends(d)} "
                  f"| {d['anywhere']:.0f} | {d['drift_ppm']:+.1f} | {_ends(k)} "
                  f"| {k['anywhere']:.0f} | {k['drift_ppm']:+.1f} |", flush=True)


def views_rows(root: Path, recs: list[str]) -> None:
    """The EVK4 by ``run_sync`` on ``root``'s built rows, every event against the shared
    view, against truth: error anywhere, at the start and end, and the windows' spread."""
    import json
    import tempfile

    from mmid.config import load_config
    from mmid.sync import run_sync

    opts = load_config({})["sync"]
    print("| row | EVK4 anywhere (start / end), every event (us) | the same, shared view (us) "
          "| windows' spread, every event / shared (us) | share of DAVIS pixels |")
    print("|---|---|---|---|---|")
    tally = {"whole": [], "shared": [], "spread": []}
    for rec in recs:
        truth = json.loads((root / "data" / "synthetic" / rec / "truth.json").read_text())
        true = ClockMap(truth["clocks"]["evk4"]["offset_us"], truth["clocks"]["evk4"]["drift"])
        cells, spread, share = {}, {}, "-"
        for view in ("whole", "shared"):
            with tempfile.TemporaryDirectory() as tmp:
                doc = run_sync(root / "work" / rec / "ingest", Path(tmp) / "sync.json",
                               Path(tmp) / "sync.png", {**opts, "event_rate_view": view}, {},
                               root / "calibration" / "rig.yaml")
            c = doc["clocks"]["evk4"]
            e = errors_us(c, true, (truth["t0_us"], truth["t1_us"]))
            tally[view].append(e["anywhere"])
            cells[view] = f"{e['anywhere']:.0f} ({abs(e['start']):.0f} / {abs(e['end']):.0f})"
            spread[view] = float(c["evidence"].get("window_spread_us", float("nan")))
            v = c["evidence"].get("event_rate_view", {})
            share = v.get("pixels_shared", {}).get("davis", share)
        tally["spread"].append(spread["shared"] / spread["whole"])
        print(f"| {rec} | {cells['whole']} | {cells['shared']} | {spread['whole']:.0f} / "
              f"{spread['shared']:.0f} | {share} |", flush=True)
    w, sh = np.array(tally["whole"]), np.array(tally["shared"])
    print(f"\nRows: {w.size}; shared view smaller error on {int((sh < w).sum())}; error median "
          f"{np.median(w):.0f} -> {np.median(sh):.0f} us, mean {w.mean():.0f} -> {sh.mean():.0f}, "
          f"worst {w.max():.0f} -> {sh.max():.0f}; windows' spread smaller on "
          f"{int((np.array(tally['spread']) < 1).sum())}, median ratio "
          f"{np.median(tally['spread']):.2f}")


def session_rows(sessions: int, members: int, duration_s: float, clock: str) -> None:
    """Rig sessions of ``members`` recordings (one ``rig_session`` each, so shared crystals;
    the synth's drift wander between recordings): the DAVIS on the synth's IMU streams, each
    recording's own mapping against the session's (``mmid.sync.pool_session``), the windows
    alone and with the record times, against truth. ``clock``: the synth's ``session_clock``
    (``restart``: offsets of their own; ``continuous``: one clock through the session)."""
    from mmid.config import load_config
    from mmid.sync import pool_session

    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    opts = load_config({})["sync"]
    _session_header()
    for records in (False, True):
        tally = _tally(("davis",))
        for s in range(sessions):
            docs, truth = {}, {}
            for k in range(members):
                rec = f"s{s}_{k}"
                spec = {"id": rec, "seed": 500 + 10 * s + k, "duration_s": duration_s,
                        "rig_session": f"bench_session_{s}",
                        "clocks": {"session_clock": clock}}
                imus, true, span = synth_imus(spec, rig)
                res = synchronize(*synth_imu_pair(imus, records), None, None,
                                  {**opts, "record_time_drift": records})
                docs[rec], truth[rec] = res.doc, (true, span)
            pooled = pool_session(docs, opts)
            for rec, (true, span) in truth.items():
                _count(tally, "davis", docs[rec], pooled[rec], true, span)
        _session_table(tally, "windows + record times" if records else "windows",
                       f"in {sessions} {clock} sessions")


def built_session_rows(root: Path, recs: list[str]) -> None:
    """``root``'s built rows: each recording's own mapping (work/{rec}/sync_measured.json)
    against its session's (work/{rec}/sync.json), against data/synthetic/{rec}/truth.json."""
    import json

    _session_header()
    tally = _tally(("davis", "evk4"))
    for rec in recs:
        truth = json.loads((root / "data" / "synthetic" / rec / "truth.json").read_text())
        own = json.loads((root / "work" / rec / "sync_measured.json").read_text())
        pooled = json.loads((root / "work" / rec / "sync.json").read_text())
        span = (truth["t0_us"], truth["t1_us"])
        for c in ("davis", "evk4"):
            true = {c: ClockMap(truth["clocks"][c]["offset_us"], truth["clocks"][c]["drift"])}
            _count(tally, c, own, pooled, true, span)
    for c in ("davis", "evk4"):
        _session_table({c: tally[c]}, "as built", f"of {root}")


def _session_header() -> None:
    print("| drift from | clock | recordings | drift err rms, own -> session (ppm) "
          "| drift err max, own -> session (ppm) | err anywhere max, own -> session (us) "
          "| err anywhere rms, own -> session (us) | session drift err / its stated, max |")
    print("|---|---|---|---|---|---|---|---|")


def _tally(clocks: tuple[str, ...]) -> dict:
    return {c: {"own": [], "pooled": [], "own_any": [], "pooled_any": [], "z": []}
            for c in clocks}


def _count(tally: dict, c: str, own: dict, pooled: dict, true: dict, span) -> None:
    a = errors_us(own["clocks"][c], true[c], span)
    b = errors_us(pooled["clocks"][c], true[c], span)
    t = tally[c]
    t["own"].append(a["drift_ppm"])
    t["pooled"].append(b["drift_ppm"])
    t["own_any"].append(a["anywhere"])
    t["pooled_any"].append(b["anywhere"])
    t["z"].append(abs(b["drift_ppm"]) / pooled["clocks"][c]["evidence"]["drift_stderr_ppm"])


def _session_table(tally: dict, way: str, where: str) -> None:
    for c, v in tally.items():
        t = {k: np.abs(np.array(x)) for k, x in v.items()}
        rms = {k: float(np.sqrt(np.mean(x ** 2))) for k, x in t.items()}
        print(f"| {way} | {c} | {t['own'].size} {where} "
              f"| {rms['own']:.2f} -> {rms['pooled']:.2f} "
              f"| {t['own'].max():.2f} -> {t['pooled'].max():.2f} "
              f"| {t['own_any'].max():.0f} -> {t['pooled_any'].max():.0f} "
              f"| {rms['own_any']:.0f} -> {rms['pooled_any']:.0f} | {t['z'].max():.1f} |",
              flush=True)


CASES = [
    # name, duration (s), gyro noise density (rad/s/sqrt(Hz)), DAVIS events per rad, events?
    ("40 s, gyro 3e-4 (datasheet-like), IMU only", 40.0, 3e-4, 0.0, False),
    ("12 s, gyro 3e-4, events 300k/900k per rad", 12.0, 3e-4, 300_000.0, True),
    ("5 s, gyro 3e-4, events 300k/900k per rad", 5.0, 3e-4, 300_000.0, True),
    ("12 s, gyro 4e-3 (13x datasheet), IMU only", 12.0, 4e-3, 0.0, False),
    ("120 s, gyro 3e-4, events 300k/900k per rad", 120.0, 3e-4, 300_000.0, True),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--synth", action="store_true",
                    help="DAVIS on mmid.synth IMU streams, seeds 1..N, several lengths")
    ap.add_argument("--synth-evk4", type=float, metavar="SECONDS",
                    help="both mappings on make_arrays recordings of this length, seeds 1..N")
    ap.add_argument("--speed-mps", type=float, default=0.15,
                    help="walking speed of --synth-evk4 (default 0.15)")
    ap.add_argument("--environments", default="corridor",
                    help="comma-separated environments of --synth-evk4 (default corridor)")
    ap.add_argument("--scale", choices=("tiny", "demo"), default="tiny",
                    help="--synth-evk4 at tiny scales (render 200 Hz) or the demo's (400 Hz)")
    ap.add_argument("--demo", type=Path, metavar="ROOT",
                    help="the demo rows of ROOT/sequences.tsv as built under ROOT (work/ and "
                    "data/synthetic/), against their truth")
    ap.add_argument("--views", action="store_true",
                    help="with --demo: the EVK4 with every event and with the shared view")
    ap.add_argument("--sheet", type=Path, help="with --demo: the sheet (default "
                    "ROOT/sequences.tsv)")
    ap.add_argument("--session", type=int, metavar="N",
                    help="N rig sessions of --members recordings of --seconds each: each "
                    "recording's own drift against the session's, against truth")
    ap.add_argument("--members", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=10.7)
    ap.add_argument("--session-clock", choices=("restart", "continuous"), default="restart",
                    help="with --session: the synth's session_clock")
    ap.add_argument("--built", action="store_true",
                    help="with --demo: each row's own clocks (sync_measured.json) against "
                    "its session's (sync.json), against truth")
    args = ap.parse_args()
    if args.session:
        session_rows(args.session, args.members, args.seconds, args.session_clock)
        return
    if args.demo:
        import csv

        with open(args.sheet or args.demo / "sequences.tsv", newline="") as f:
            rows = [r["id"] for r in csv.DictReader(f, delimiter="\t")
                    if r["source"].startswith("synth:")]
        (built_session_rows if args.built else views_rows if args.views else demo_rows)(
            args.demo, rows)
        return
    if args.synth_evk4:
        synth_evk4_rows(args.seeds, args.synth_evk4, args.speed_mps,
                        args.environments.split(","), args.scale)
        return
    if args.synth:
        synth_table(args.seeds)
        return
    print("| case | clock | seeds ok | mid offset err max / rms (us) | err anywhere max (us) "
          "| drift err max / rms (ppm) | sync time / recording (s) |")
    print("|---|---|---|---|---|---|---|")
    for name, dur, nd, k, with_events in CASES:
        errs: dict[str, list] = {"davis": [], "evk4": []}
        ok = 0
        times = []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            rec = make_recording(seed, dur, gyro_density=nd, davis_k=max(k, 1.0),
                                 evk4_k=3 * max(k, 1.0), with_events=with_events,
                                 lazy=dur > 40)
            t = time.process_time()
            res = synchronize(rec["ref"], rec["davis"], rec.get("davis_events"),
                              rec.get("evk4_events"), {})
            times.append(time.process_time() - t)
            ok += not res.failures
            for name_c in (("davis", "evk4") if with_events else ("davis",)):
                c = res.doc["clocks"][name_c]
                est, true = ClockMap(c["offset_us"], c["drift"]), rec["clocks"][name_c]
                errs[name_c].append((mid_error_us(est, true, rec["span"]),
                                     max_error_us(est, true, rec["span"]),
                                     (est.drift - true.drift) * 1e6))
        for name_c, rows in errs.items():
            if not rows:
                continue
            e = np.array(rows)
            print(f"| {name} | {name_c} | {ok}/{args.seeds} | {np.abs(e[:, 0]).max():.0f} / "
                  f"{np.sqrt((e[:, 0] ** 2).mean()):.0f} | {e[:, 1].max():.0f} | "
                  f"{np.abs(e[:, 2]).max():.1f} / {np.sqrt((e[:, 2] ** 2).mean()):.1f} | "
                  f"{np.mean(times):.2f} |")


if __name__ == "__main__":
    main()
