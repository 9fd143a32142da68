"""Calibration variants on a built tree's synthetic rows, against their truth.

    .venv/bin/python benchmarks/bench_calibrate_built.py ROOT [--camera evk4] [--jobs 2] \
        [--variant NAME=OPTIONS_JSON ...] [--src NAME=DIR ...] [--rows ID ...] --out DIR

ROOT is a project tree after its rows' ``work/{rec}/sync.json`` were made (``snakemake
work/{rec}/sync.json``, or ``data``), with ``data/synthetic/{rec}/truth.json`` beside them.
Each row is calibrated alone (its own rig session) from its ingest and sync, once per
variant, each in a process of its own: ``--variant`` gives calibrate options as JSON (``{}``
is the defaults); ``--src NAME=DIR`` runs the defaults with another checkout's ``src`` on
PYTHONPATH (the code before a change, side by side). Per row and variant it prints the
camera's rotation error against the truth (deg, and px at the row's resolution), the error
of its centre (mm), the pairs used and the estimate that ran; then per variant the median
and worst error and the rows over the bound at a reduced resolution (DAVIS 0.5 / EVK4 1 px).
The calibration documents are kept under ``--out``.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from mmid.rig import rotation_angle_deg

BOUND_PX = {"davis": 0.5, "evk4": 1.0}


def _pair(text: str) -> tuple[str, str]:
    name, eq, value = text.partition("=")
    if not eq or not name:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE")
    return name, value


def run_one(root: Path, rec: str, cam: str, options: str, src: str | None, out: Path
            ) -> str | None:
    """Calibrate one row as its own session; the error text where the process failed."""
    opts = out.with_suffix(".options.json")
    opts.write_text(options)
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src
    cmd = [sys.executable, "-m", "mmid.cli", "calibrate",
           "--ingest", str(root / "work" / rec / "ingest"),
           "--sync", str(root / "work" / rec / "sync.json"),
           "--rig", str(root / "calibration" / "rig.yaml"), "--out", str(out),
           "--figures", str(out.with_suffix(".figures")), "--cameras", cam,
           "--options", str(opts)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    return None if done.returncode == 0 else done.stderr[-600:]


def errors(doc: dict, truth: dict, cam: str) -> dict:
    """One camera's calibration against the truth: rotation (deg, px), centre (mm), the
    pairs and the estimate that ran."""
    c = doc["cameras"][cam]
    est, true = np.asarray(c["T_cam_ref"]), np.asarray(truth["T_cam_ref"][cam])
    deg = rotation_angle_deg(est[:3, :3] @ true[:3, :3].T)
    centre = -est[:3, :3].T @ est[:3, 3] + true[:3, :3].T @ true[:3, 3]
    return {"deg": deg, "px": float(np.asarray(c["K"])[0][0] * np.deg2rad(deg)),
            "mm": 1000 * float(np.linalg.norm(centre)), "pairs": len(c["pairs"]),
            "estimate": c.get("estimate"), "refined": bool(c["refined"])}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--camera", default="evk4", choices=sorted(BOUND_PX))
    ap.add_argument("--variant", type=_pair, action="append", default=[],
                    metavar="NAME=OPTIONS_JSON")
    ap.add_argument("--src", type=_pair, action="append", default=[], metavar="NAME=DIR")
    ap.add_argument("--rows", nargs="*")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    # the other checkouts first: they are the reference the variants are read against
    variants: dict[str, tuple[str, str | None]] = {}
    for name, d in args.src:
        src = Path(d).resolve()
        if not (src / "mmid" / "__init__.py").is_file():
            # else the import falls through to this checkout's installed mmid, unnoticed
            raise SystemExit(f"--src {name}={d}: no mmid package there (give a checkout's src)")
        variants[name] = ("{}", str(src))
    for name, text in args.variant:
        if name in variants:
            raise SystemExit(f"--variant {name}: the name is taken")
        variants[name] = (json.dumps(json.loads(text)), None)
    if not variants:
        variants = {"defaults": ("{}", None)}
    recs = sorted(p.parent.name for p in (args.root / "data" / "synthetic").glob("*/truth.json")
                  if (args.root / "work" / p.parent.name / "sync.json").is_file())
    if args.rows:
        missing = sorted(set(args.rows) - set(recs))
        if missing:
            raise SystemExit(f"{args.root}: no built synthetic row {', '.join(missing)}")
        recs = [r for r in recs if r in args.rows]
    if not recs:
        raise SystemExit(f"{args.root}: no synthetic row with a work/{{rec}}/sync.json")
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(rec, name, args.out / f"{rec}.{name}.json") for rec in recs for name in variants]

    def run(job: tuple[str, str, Path]) -> str | None:
        rec, name, out = job
        options, src = variants[name]
        return run_one(args.root, rec, args.camera, options, src, out)

    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        failures = list(pool.map(run, jobs))
    table: dict[str, dict[str, dict]] = {rec: {} for rec in recs}
    for (rec, name, out), failed in zip(jobs, failures, strict=True):
        if failed:
            print(f"{rec} {name}: calibrate failed: {failed}", file=sys.stderr)
            continue
        truth = json.loads((args.root / "data" / "synthetic" / rec / "truth.json").read_text())
        table[rec][name] = errors(json.loads(out.read_text()), truth, args.camera)
    names = list(variants)
    print(f"{args.camera}, each row its own session: rotation error deg (px), centre error, "
          "pairs, estimate")
    print("| row | " + " | ".join(names) + " |")
    print("|---" * (len(names) + 1) + "|")
    for rec, got in table.items():
        cells = []
        for n in names:
            e = got.get(n)
            cells.append("failed" if e is None else
                         f"{e['deg']:.3f} ({e['px']:.2f} px), {e['mm']:.1f} mm, {e['pairs']}, "
                         f"{e['estimate']}{'' if e['refined'] else ' (prior kept)'}")
        print(f"| {rec} | " + " | ".join(cells) + " |")
    for n in names:
        deg = np.array([g[n]["deg"] for g in table.values() if n in g])
        px = np.array([g[n]["px"] for g in table.values() if n in g])
        if deg.size:
            print(f"{n}: median {np.median(deg):.3f} deg, worst {deg.max():.3f} deg "
                  f"({px.max():.2f} px); over {BOUND_PX[args.camera]:g} px: "
                  f"{int((px > BOUND_PX[args.camera]).sum())} of {deg.size}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
