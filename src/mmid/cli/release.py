"""The `mmid verify` command: a release's checksums, listings, splits and schemas."""

from __future__ import annotations

import argparse
from pathlib import Path


def _cmd_verify(args: argparse.Namespace) -> int:
    from mmid.dataset import verify_release

    problems = verify_release(args.release)
    for msg in problems:
        print(f"{args.release}: {msg}")
    if problems:
        print(f"{args.release}: {len(problems)} problem(s)")
        return 1
    print(f"{args.release}: OK")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("verify", help="check a release's checksums and schemas")
    p.add_argument("release", type=Path)
    p.set_defaults(func=_cmd_verify)
