"""The ``mmid sync`` command."""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    from mmid.sync import load_options, run_sync

    figure = Path(args.figure) if args.figure else Path(args.out_json).with_suffix(".png")
    manual = {"davis": args.davis_offset_us, "evk4": args.evk4_offset_us}
    rig = args.rig
    if rig is None and args.config:
        # As the workflow's sync: the config's rig, relative to the config's folder (the
        # workflow's working directory).
        from mmid.config import load_config

        rig = Path(args.config).parent / load_config(args.config)["calibration"]
    run_sync(Path(args.ingest_dir), Path(args.out_json), figure, load_options(args.config),
             manual, Path(rig) if rig else None)
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    # The description is the first line of mmid.sync.run_sync's docstring, which this
    # module does not import (mmid --help stays light).
    p = subparsers.add_parser("sync", help="map the DAVIS and EVK4 clocks onto the D435i clock",
                              description="Synchronize one recording's clocks: writes "
                                          "``out_json`` (sync.json) and ``figure``.")
    p.add_argument("ingest_dir", metavar="INGEST_DIR")
    p.add_argument("out_json", metavar="OUT_JSON")
    p.add_argument("--figure", help="quality figure (default: OUT_JSON with .png)")
    p.add_argument("--config", help="config.yaml (its sync section; default: all defaults)")
    p.add_argument("--rig", help="rig.yaml: the EVK4's event-rate route then takes the view "
                                 "both event cameras share (default: the config's "
                                 "calibration; without --config, every event)")
    p.add_argument("--davis-offset-us", type=float, default=None,
                   help="manual DAVIS offset (µs), replaces the estimate")
    p.add_argument("--evk4-offset-us", type=float, default=None,
                   help="manual EVK4 offset (µs), replaces the estimate")
    p.set_defaults(func=_run)
