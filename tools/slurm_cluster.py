"""A single-node SLURM cluster from Debian's packages, all its state under DIR (root only).

    python tools/slurm_cluster.py up DIR [--lifetime SECONDS]   start it; prints its SLURM_CONF
    python tools/slurm_cluster.py down DIR                      cancel its jobs, stop its daemons
    python tools/slurm_cluster.py status DIR                    sinfo of it

The work is mmid.cluster.testbed's (docs/cluster.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mmid.cluster import testbed
from mmid.errors import ClusterSetupError


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("action", choices=["up", "down", "status"])
    ap.add_argument("dir", type=Path, help="the cluster's directory (all its state)")
    ap.add_argument("--lifetime", type=int, default=3600,
                    help="seconds after which every daemon stops by itself (default 3600)")
    args = ap.parse_args(argv)
    try:
        if args.action == "up":
            c = testbed.start(args.dir, lifetime_s=args.lifetime)
            print(f"export SLURM_CONF={c.conf}")
            print(f"# node {c.node}, partition {c.partition}, account {c.account}; "
                  f"stops by itself in {args.lifetime} s", file=sys.stderr)
        elif args.action == "down":
            testbed.stop(args.dir)
        else:
            print(testbed.attach(args.dir).run("sinfo"), end="")
    except ClusterSetupError as e:
        print(f"slurm_cluster: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
