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


def _member(text: str) -> tuple[str, Path]:
    rec, sep, path = text.partition("=")
    if not sep or not rec or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: give REC=SYNC_MEASURED_JSON")
    return rec, Path(path)


def _run_session(args: argparse.Namespace) -> int:
    from mmid.errors import SyncInputError
    from mmid.sync import load_options, run_session_sync

    recs = [rec for rec, _ in args.measured]
    twice = sorted({r for r in recs if recs.count(r) > 1})
    if twice:
        raise SyncInputError(f"mmid sync-session: recordings {twice} given more than once")
    run_session_sync(args.rec, dict(args.measured), Path(args.out_json),
                     load_options(args.config))
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    # The description starts with the first line of mmid.sync.run_sync's docstring, which
    # this module does not import (mmid --help stays light).
    p = subparsers.add_parser("sync", help="map the DAVIS and EVK4 clocks onto the D435i clock",
                              description="Synchronize one recording's clocks, measured "
                                          "alone: writes ``out_json`` and ``figure``. (The "
                                          "workflow's sync_measured.json; for a recording in "
                                          "no rig session, its sync.json as it is.)")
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

    p = subparsers.add_parser(
        "sync-session", help="a recording's clocks with its rig session's drift",
        description="Write REC's sync.json with the DAVIS and EVK4 drift pooled over its rig "
                    "session: every recording of the session as REC=SYNC_MEASURED_JSON (what "
                    "`mmid sync` wrote for each). A session of one recording is left as "
                    "measured.")
    p.add_argument("rec", metavar="REC")
    p.add_argument("out_json", metavar="OUT_JSON")
    p.add_argument("measured", metavar="REC=SYNC_MEASURED_JSON", nargs="+", type=_member)
    p.add_argument("--config", help="config.yaml (its sync section; default: all defaults)")
    p.set_defaults(func=_run_session)
