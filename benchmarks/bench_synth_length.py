"""Synthesis cost against recording length: CPU-s per recorded second and peak memory.

Each recording is one whole ``mmid synth`` process (as the synth rule runs it), measured from
outside by the kernel's accounting of that child alone (``os.wait4``): user+sys CPU seconds,
wall seconds and peak resident memory. Memory flat in the duration means the peak stays put
as the recording gets longer (the long arrays are spilled beside the bag: mmid.synth.spill).

    .venv/bin/python benchmarks/bench_synth_length.py --durations 10.7 60 --res demo \
        --out /tmp/mmid-synth-length

``--res native`` renders every camera at the rig's own resolution (D435i 1920x1080 colour and
1280x720 depth, DAVIS 346x260, EVK4 1280x720); ``demo`` uses config.yaml's scales. ``--threads``
sets the synthesis threads (NUMBA_NUM_THREADS; 1 for CPU-s per recorded second on one core).
``--src DIR`` measures another checkout's ``src`` (PYTHONPATH) side by side.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _config(res: str, out: Path) -> Path:
    doc = yaml.safe_load((ROOT / "config.yaml").read_text())
    if res == "native":
        doc.setdefault("synth", {})["scale"] = {"d435i_color": 1.0, "d435i_depth": 1.0,
                                                "davis": 1.0, "evk4": 1.0}
    path = out / f"config_{res}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def run_one(res: str, duration: float, args: argparse.Namespace, src: Path | None
            ) -> dict[str, float]:
    out = args.out / f"{res}_{duration:g}s_{'b' if src else 'a'}"
    shutil.rmtree(out, ignore_errors=True)
    env = dict(os.environ, NUMBA_NUM_THREADS=str(args.threads))
    if src is not None:
        env["PYTHONPATH"] = str(src)
    cmd = [sys.executable, "-m", "mmid.cli", "synth", "--id", "bench", "--seed", str(args.seed),
           "--environment", args.environment, "--activity", args.activity, "--format", "ros1",
           "--trajectory", "teleop", "--config", str(_config(res, args.out)),
           "--rig", str(ROOT / "calibration" / "rig.yaml"), "--duration", f"{duration:g}",
           str(out)]
    t0 = time.perf_counter()
    with open(args.out / f"{out.name}.log", "wb") as log:
        proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: see {args.out / (out.name + '.log')}")
    size = sum(p.stat().st_size for p in (out / "bag").rglob("*") if p.is_file())
    if not args.keep:
        shutil.rmtree(out)
    cpu = usage.ru_utime + usage.ru_stime
    return {"wall_s": wall, "cpu_s": cpu, "cpu_per_s": cpu / duration,
            "peak_mib": usage.ru_maxrss / 1024, "bag_mb": size / 1e6}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[10.7, 60.0])
    ap.add_argument("--res", nargs="+", choices=("demo", "native"), default=["demo"])
    ap.add_argument("--environment", default="office")
    ap.add_argument("--activity", default="people")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--src", type=Path, help="another checkout's src, measured after each")
    ap.add_argument("--keep", action="store_true", help="keep the bags")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"mmid synth, {args.environment}, {args.activity}, teleop, seed {args.seed}, "
          f"{args.threads} thread(s); one process each", flush=True)
    print("| resolution | recorded s | tree | wall s | CPU s | CPU-s per recorded s | "
          "peak MiB | bag MB |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |", flush=True)
    for res in args.res:
        for d in args.durations:
            for tree, src in (("this", None), ("--src", args.src)):
                if tree == "--src" and src is None:
                    continue
                r = run_one(res, d, args, src)
                print(f"| {res} | {d:g} | {tree} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                      f"{r['cpu_per_s']:.2f} | {r['peak_mib']:.0f} | {r['bag_mb']:.0f} |",
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
