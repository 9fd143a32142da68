"""The `mmid calibrate` command: refine the event cameras' extrinsics of one rig session."""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    from mmid.calibrate import EVENT_CAMERAS, run_calibrate
    from mmid.formats.files import read_json

    options = read_json(args.options) if args.options else {}
    cameras = args.cameras or list(EVENT_CAMERAS)
    doc = run_calibrate(args.ingest, args.sync, args.rig, args.out,
                        args.figures or args.out.parent, options, cameras)
    # `refined` is the decision; the flag is only what to tell the person
    for c in cameras:
        entry = doc["cameras"][c]
        if not entry["refined"]:
            print(f"{c}: prior kept: {entry['flag']}")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("calibrate", help="refine the event cameras' extrinsics")
    p.add_argument("--ingest", type=Path, nargs="+", required=True,
                   help="ingest directories of the rig session's recordings")
    p.add_argument("--sync", type=Path, nargs="+", required=True,
                   help="their sync.json files, in the same order")
    p.add_argument("--rig", type=Path, default=Path("calibration/rig.yaml"))
    p.add_argument("--out", type=Path, required=True, help="calibration.json to write")
    p.add_argument("--figures", type=Path, help="figure directory (default: next to --out)")
    # default (None): every event camera, mmid.calibrate.EVENT_CAMERAS
    p.add_argument("--cameras", nargs="+")
    p.add_argument("--options", type=Path, help="JSON file with the calibrate options")
    p.set_defaults(func=_run)
