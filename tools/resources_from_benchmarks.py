"""workflow/resources.yaml from a local build's benchmarks: each rule's threads, mem_mb, runtime.

    python tools/resources_from_benchmarks.py [BENCH_DIR] [--out workflow/resources.yaml]
        [--only RULE ... --source TEXT]

BENCH_DIR (default benchmarks/out) is what `snakemake --cores 2 release` leaves (with logs/,
whose last lines give each job's exact peak memory and CPU time); the margins
are mmid.cluster.resources's, stated in the file's header. With ``--only``, just those rules
are measured from BENCH_DIR (a new rule, measured without re-measuring the rest); every other
rule keeps the figures the table at ``--out`` holds, and ``--source`` must say where both come
from.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from mmid.cluster.resources import kept_measurements, measure, render_table
from mmid.errors import ClusterUnfit

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bench_dir", nargs="?", type=Path, default=ROOT / "benchmarks" / "out")
    ap.add_argument("--out", type=Path, default=ROOT / "workflow" / "resources.yaml")
    ap.add_argument("--logs", type=Path, default=None,
                    help="the build's logs/, for the kernel's figures of each job (default: "
                         "logs/ beside BENCH_DIR's benchmarks/, where there is one)")
    ap.add_argument("--source", help="which build was measured (default: the commit, today)")
    ap.add_argument("--only", nargs="+", metavar="RULE",
                    help="measure only these rules; the others keep the table's figures")
    args = ap.parse_args(argv)
    if args.only and not args.source:
        ap.error("--only needs --source, naming the builds of both the kept and the new rows")
    if not args.bench_dir.is_dir():
        print(f"{args.bench_dir}: no benchmarks (run `snakemake --cores 2 release` first)",
              file=sys.stderr)
        return 1
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT,
                            capture_output=True, text=True, timeout=10).stdout.strip()
    source = args.source or (f"a local `snakemake --cores 2 release` at {commit or '?'}, "
                             f"{time.strftime('%Y-%m-%d')}")
    try:
        logs = args.logs or args.bench_dir.resolve().parent.parent / "logs"
        measured = measure(args.bench_dir, logs if logs.is_dir() else None)
        if args.only:
            missing = sorted(set(args.only) - set(measured))
            if missing:
                raise ClusterUnfit(f"{args.bench_dir}: no benchmarks of {missing}")
            kept = kept_measurements(args.out)
            measured = dict(sorted({**kept, **{r: measured[r] for r in args.only}}.items()))
        text = render_table(measured, source)
    except ClusterUnfit as e:
        print(f"resources_from_benchmarks: {e}", file=sys.stderr)
        return 1
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    tmp.write_text(text)
    tmp.replace(args.out)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
