"""The ``mmid reproject`` command."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("reproject", help="depth and RGB into each event camera")
    p.add_argument("ingest_dir", type=Path)
    p.add_argument("sync_json", type=Path)
    p.add_argument("calib_json", type=Path)
    p.add_argument("out_dir", type=Path)
    p.add_argument("--figure", type=Path, help="valid-density figure (default out_dir/../qa/)")
    p.add_argument("--cameras", nargs="+", default=["davis", "evk4"])
    p.add_argument("--options", type=Path, help="JSON file with the reproject options")
    p.add_argument("--summary", type=Path, help="write the summary JSON here")

    def _run(args: argparse.Namespace) -> int:
        from mmid.formats.files import read_json, write_json
        from mmid.reproject import run_reproject

        options = read_json(args.options) if args.options else {}
        figure = args.figure or args.out_dir.parent / "qa" / "valid_density.png"
        summary = run_reproject(args.ingest_dir, args.sync_json, args.calib_json, args.out_dir,
                                figure, options, args.cameras)
        if args.summary:
            write_json(args.summary, summary)
        return 0

    p.set_defaults(func=_run)
