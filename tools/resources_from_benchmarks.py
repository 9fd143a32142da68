"""workflow/resources.yaml from a local build's benchmarks: each rule's threads, mem_mb, runtime.

    python tools/resources_from_benchmarks.py [BENCH_DIR] [--out workflow/resources.yaml]

BENCH_DIR (default benchmarks/out) is what `snakemake --cores 2 release` leaves; the margins
are mmid.cluster.resources's, stated in the file's header.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from mmid.cluster.resources import measure, render_table
from mmid.errors import ClusterUnfit

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bench_dir", nargs="?", type=Path, default=ROOT / "benchmarks" / "out")
    ap.add_argument("--out", type=Path, default=ROOT / "workflow" / "resources.yaml")
    ap.add_argument("--source", help="which build was measured (default: the commit, today)")
    args = ap.parse_args(argv)
    if not args.bench_dir.is_dir():
        print(f"{args.bench_dir}: no benchmarks (run `snakemake --cores 2 release` first)",
              file=sys.stderr)
        return 1
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT,
                            capture_output=True, text=True, timeout=10).stdout.strip()
    source = args.source or (f"a local `snakemake --cores 2 release` at {commit or '?'}, "
                             f"{time.strftime('%Y-%m-%d')}")
    try:
        text = render_table(measure(args.bench_dir), source)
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
