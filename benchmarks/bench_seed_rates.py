"""Event rates of the seed-scale sheet, against Table II: some of its rows synthesised for a few
seconds each, their rates projected to the sheet's 50 x 10.7 s.

    python benchmarks/bench_seed_rates.py [--sheet benchmarks/sheets/seed_scale.tsv]
        [--config benchmarks/sheets/seed_scale.yaml] [--every 5] [--seconds 2] [--jobs 2]

Every ``--every``-th row is synthesised (its real bag and truth, in a temporary folder) for
``--seconds`` instead of its 10.7 s, from the start of its teleoperated path (a lamp switch
after the excerpt's end left out); each camera's events per second come from the truth's
counts. The projection gives every row of the sheet the
mean rate of the measured rows of its environment and lighting (all measured rows where none
matches) and sums over the rows' configured durations: a projection from excerpts, not a count
of the built sheet. Prints per row and in total, beside Table II (282.88M DAVIS, 1.414B EVK4).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TABLE_II = {"davis": 282.88e6, "evk4": 1.414e9}


def _measure(args: tuple) -> dict:
    """One row synthesised (in a child process): its events a second per camera."""
    spec, rig = args
    from mmid.runtime import limit_threads
    from mmid.synth import run_synth

    limit_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t0 = time.process_time()
        run_synth(spec, rig, d / "bag", d / "truth.npz", d / "truth.json")
        cpu = time.process_time() - t0
        counts = json.loads((d / "truth.json").read_text())["counts"]["events"]
    return {"id": spec["id"], "rates": {c: n / spec["duration_s"] for c, n in counts.items()},
            "cpu_s": cpu}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sheet", type=Path, default=ROOT / "benchmarks/sheets/seed_scale.tsv")
    ap.add_argument("--config", type=Path, default=ROOT / "benchmarks/sheets/seed_scale.yaml")
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)

    from mmid.config import load_config, load_sequences
    from mmid.synth.spec import row_spec

    config = load_config(args.config)
    rows = load_sequences(args.sheet)
    duration = float(config["synth"]["duration_s"])
    picked = list(rows)[::args.every]
    specs = []
    for rec in picked:
        spec = {**row_spec(config["synth"], rows[rec], rec), "duration_s": args.seconds}
        lights = spec.get("lights") or {}
        if lights.get("switch_s"):  # the excerpt ends before a later switch: not in it
            spec["lights"] = {**lights, "switch_s": [t for t in lights["switch_s"]
                                                     if t < args.seconds]}
        specs.append((spec, ROOT / config["calibration"]))
    ctx = mp.get_context("spawn")  # a fresh interpreter each: no numba state shared
    with ctx.Pool(args.jobs, maxtasksperchild=1) as pool:
        measured = {m["id"]: m for m in pool.imap(_measure, specs)}
    print(f"{len(measured)} of {len(rows)} rows synthesised for {args.seconds:g} s each "
          f"({args.sheet.name}, {args.config.name})\n")
    print("| row | environment | lighting | activity | DAVIS Mev/s | EVK4 Mev/s | synth CPU-s |")
    print("|---|---|---|---|---|---|---|")
    for rec, m in measured.items():
        r = rows[rec]
        print(f"| {rec} | {r['environment']} | {r['lighting']} | {r.get('activity') or 'static'} "
              f"| {m['rates']['davis'] / 1e6:.3f} | {m['rates']['evk4'] / 1e6:.3f} "
              f"| {m['cpu_s']:.0f} |")
    total = {"davis": 0.0, "evk4": 0.0}
    for row in rows.values():
        like = [m for k, m in measured.items()
                if (rows[k]["environment"], rows[k]["lighting"])
                == (row["environment"], row["lighting"])] or list(measured.values())
        for cam in total:
            total[cam] += sum(m["rates"][cam] for m in like) / len(like) * duration
    print()
    for cam, n in total.items():
        print(f"{cam}: projected {n / 1e6:,.1f}M events over the sheet "
              f"({len(rows)} x {duration:g} s), Table II {TABLE_II[cam] / 1e6:,.1f}M "
              f"({n / TABLE_II[cam]:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
