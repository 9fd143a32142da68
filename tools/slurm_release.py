"""The release built locally and by a real single-node SLURM cluster, compared byte for byte.

    python tools/slurm_release.py [--dir DIR] [--faults] [--lifetime SECONDS]
    (make release-slurm)

Exits 1 on any difference between the two builds' SHA256SUMS, a failed build, or code changed
while they ran; the cluster is stopped in every case. The scheduler's record of every job is
printed and, with the rest of the figures, written to DIR/report.json. The work is
mmid.cluster.twobuilds's (docs/cluster.md).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from mmid.cluster import accounting, twobuilds
from mmid.errors import ClusterSetupError, ClusterUnfit

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dir", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp"))
                    / "mmid-release-slurm", help="where both builds and the cluster go")
    ap.add_argument("--faults", action="store_true",
                    help="scancel a job and set the node DOWN mid-build, then rerun")
    ap.add_argument("--lifetime", type=int, default=3 * 3600,
                    help="seconds after which the cluster stops by itself (default 3 h)")
    args = ap.parse_args(argv)
    try:
        report, failures = twobuilds.run(args.dir, ROOT, faults=args.faults,
                                         lifetime_s=args.lifetime)
    except (ClusterSetupError, ClusterUnfit) as e:
        print(f"slurm_release: {e}", file=sys.stderr)
        return 1
    print(f"local build: {report.get('local_wall_s')} s; SLURM build: "
          f"{report.get('slurm_runs')}; faults: {report.get('faults_done', 'none')}")
    if "scheduler" in report:
        print(accounting.format_summary(report["scheduler"]))
    if report.get("identical"):
        print(f"SHA256SUMS identical: {report['files']} files (and baseline/SHA256SUMS)")
    for f in failures:
        print(f"DIFFERENCE: {f}", file=sys.stderr)
    print(f"report: {args.dir / 'report.json'}, log: {args.dir / 'build.log'}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
