"""Clock-sync accuracy over seeds on the generator of tests/sync/test_sync_accuracy.py, and runtime.

    .venv/bin/python benchmarks/bench_sync.py [--seeds 10] [--synth] [--synth-evk4 S]

With ``--synth``: the DAVIS mapping on the IMU streams of mmid.synth recordings (the synth's
own trajectory, IMU model and clock draws; tests/sync/test_sync_synth_accuracy.py) over seeds
1..N and recording lengths, instead of the in-test generator. With ``--synth-evk4 S``: both
mappings on whole ``make_arrays`` recordings of S seconds at tiny scales (rendered events;
about half a CPU second per recorded second), one row per seed 1..N.

Prints a markdown table: per case, the largest and RMS error over the seeds of the offset in
the middle of the recording, of the mapping anywhere in the recording, and of the drift.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sync"))
from helpers.sync_recordings import make_recording, max_error_us, mid_error_us  # noqa: E402
from test_sync_synth_accuracy import errors_us, synth_imus  # noqa: E402

from mmid.rig import load_rig  # noqa: E402
from mmid.sync import ClockMap, Imu, synchronize  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def synth_table(seeds: int) -> None:
    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    print("| length | seeds ok | mid offset err max / rms (us) | err anywhere max (us) "
          "| drift err max / rms (ppm) | stated drift stderr, median (ppm) "
          "| max drift err / stated |")
    print("|---|---|---|---|---|---|---|")
    for dur in (5.0, 10.0, 20.0, 30.0, 40.0):
        rows, stated, ok = [], [], 0
        for seed in range(1, seeds + 1):
            imus, clocks, span = synth_imus({"id": "b", "seed": seed, "duration_s": dur}, rig)
            res = synchronize(Imu(imus["d435i_imu"][0].astype(float), imus["d435i_imu"][1]),
                              Imu(imus["davis_imu"][0].astype(float), imus["davis_imu"][1]),
                              None, None, {})
            entry = res.doc["clocks"]["davis"]
            ok += not [f for f in res.failures if f.clock == "davis"]
            rows.append(errors_us(entry, clocks["davis"], span))
            stated.append(entry["evidence"]["drift_stderr_ppm"])
        e, st = np.array(rows), np.array(stated)
        print(f"| {dur:.0f} s | {ok}/{seeds} | {np.abs(e[:, 0]).max():.0f} / "
              f"{np.sqrt((e[:, 0] ** 2).mean()):.0f} | {e[:, 1].max():.0f} | "
              f"{np.abs(e[:, 2]).max():.1f} / {np.sqrt((e[:, 2] ** 2).mean()):.1f} | "
              f"{np.median(st):.1f} | {np.abs(e[:, 2] / st).max():.1f} |")

def synth_evk4_rows(seeds: int, duration_s: float, speed_mps: float) -> None:
    from test_sync_synth_accuracy import TINY

    from mmid.sync import EventStream
    from mmid.synth import make_arrays

    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    print("| seed | DAVIS anywhere (us), drift err (ppm) | EVK4 mid / anywhere (us) "
          "| EVK4 drift err, stated (ppm) | event-rate route, gyro route (ppm, err +/- stated) "
          "| routes (sigma) | sync CPU (s) |")
    print("|---|---|---|---|---|---|---|")
    for seed in range(1, seeds + 1):
        # A slow walk: the corridor is 25 m long, and at the default 0.4 m/s a recording
        # longer than about a minute walks out of its far end.
        rec = make_arrays({"id": "b", "seed": seed, "duration_s": duration_s,
                           "environment": "corridor", "render_rate_hz": 200.0, "scale": TINY,
                           "trajectory": {"speed_mps": speed_mps, "yaw_rate_peak": 1.5,
                                          "pitch_rate_peak": 0.6}}, rig)
        imu = rec.imu
        t = time.process_time()
        res = synchronize(Imu(imu["d435i_imu"].t.astype(float), imu["d435i_imu"].samples.gyro),
                          Imu(imu["davis_imu"].t.astype(float), imu["davis_imu"].samples.gyro),
                          EventStream.from_array(rec.events["davis"].t),
                          EventStream.from_array(rec.events["evk4"].t), {})
        cpu = time.process_time() - t
        span = (float(rec.t0_us), float(rec.t1_us))
        _, d_any, d_drift = errors_us(res.doc["clocks"]["davis"], rec.clocks["davis"], span)
        e = res.doc["clocks"]["evk4"]
        mid, anywhere, drift = errors_us(e, rec.clocks["evk4"], span)
        ev, true_ppm = e["evidence"], rec.clocks["evk4"].drift * 1e6
        g = ev.get("gyro_drift_route", {})
        print(f"| {seed}{' (refused)' if res.failures else ''} | {d_any:.0f}, {d_drift:+.1f} "
              f"| {mid:+.0f} / {anywhere:.0f} | {drift:+.1f}, {ev.get('drift_stderr_ppm')} "
              f"| {ev.get('drift_windows_ppm', float('nan')) - true_ppm:+.1f} +/- "
              f"{ev.get('drift_windows_stderr_ppm')}, "
              f"{g.get('drift_fit_ppm', float('nan')) - true_ppm:+.1f} +/- "
              f"{g.get('drift_fit_stderr_ppm')}{'' if g.get('used_for_drift') else ' (unused)'} "
              f"| {ev.get('drift_routes_sigma')} | {cpu:.2f} |", flush=True)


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
    args = ap.parse_args()
    if args.synth_evk4:
        synth_evk4_rows(args.seeds, args.synth_evk4, args.speed_mps)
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
