"""The `mmid export` command: one recording's release folder from its work/ intermediates."""

from __future__ import annotations

import argparse
from pathlib import Path


def _cmd_export(args: argparse.Namespace) -> int:
    from mmid.export import export_recording
    from mmid.formats.work_layout import WorkLayout

    w, rec = WorkLayout(args.work), args.rec
    export_recording(rec, {"id": rec}, w.ingest(rec), w.sync(rec),
                     w.calibration(args.session or rec), w.aligned(rec), w.render(rec),
                     args.bag, args.out or w.export(rec), {}, args.cameras)
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("export", help="export one recording's release folder")
    p.add_argument("rec")
    p.add_argument("--work", default="work", type=Path)
    p.add_argument("--bag", required=True, type=Path)
    p.add_argument("--session", default=None)
    p.add_argument("--cameras", nargs="+", default=["davis", "evk4"])
    p.add_argument("--out", type=Path, default=None)
    p.set_defaults(func=_cmd_export)
