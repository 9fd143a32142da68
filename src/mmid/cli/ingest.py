"""The ``mmid inspect`` and ``mmid ingest`` commands."""

from __future__ import annotations

import argparse
from pathlib import Path


def _options_from(args: argparse.Namespace) -> dict:
    opts: dict = {}
    if getattr(args, "config", None):
        from mmid.config import load_config

        opts = load_config(args.config)["ingest"]
    if getattr(args, "require", None):
        opts = dict(opts)
        opts["required_streams"] = sorted(set(opts.get("required_streams", [])) |
                                          set(args.require))
    return opts


def _cmd_inspect(args: argparse.Namespace) -> int:
    from mmid.runtime import import_numba

    import_numba()  # before mmid.ingest (its modules import numba)
    from mmid.formats.files import dumps_json
    from mmid.ingest import format_inspect, inspect_bag

    summary = inspect_bag(_bag(args), _options_from(args))
    print(dumps_json(summary) if args.json else format_inspect(summary))
    return 0


def _bag(args: argparse.Namespace) -> Path | list[Path]:
    bags = [Path(b) for b in args.bag]
    return bags[0] if len(bags) == 1 else bags


def _rig(args: argparse.Namespace) -> Path | None:
    if getattr(args, "rig", None):
        return Path(args.rig)
    if getattr(args, "config", None):
        from mmid.config import load_config

        return Path(load_config(args.config)["calibration"])
    return None


def _cmd_ingest(args: argparse.Namespace) -> int:
    from mmid.runtime import import_numba

    import_numba()  # before mmid.ingest (its modules import numba)
    from mmid.ingest import plot_event_rate, run_ingest

    out = Path(args.out)
    report = run_ingest(_bag(args), out, _options_from(args), _rig(args))
    if args.qa:
        plot_event_rate(out, Path(args.qa))
    for kind, streams in report["streams"].items():
        for name, info in streams.items():
            print(f"{kind:12s} {name:24s} {info.get('count', '')}")
    for r in report["repairs"]:
        print(f"repair: {r['stream']} {r['kind']} x{r['count']} ({r['policy']})")
    check = report["camera_info_check"]
    print(f"camera_info: {check['result']}" + (f" ({check['rig']})" if check["rig"] else ""))
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("inspect", help="list a bag's topics and the stream mapping")
    p.add_argument("bag", nargs="+", help=".bag, rosbag2 directory, .db3 or .mcap, a directory "
                                          "of split files, or the split files themselves")
    p.add_argument("--config", help="config.yaml whose ingest section to use")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_cmd_inspect, require=None)
    p = subparsers.add_parser("ingest", help="ingest one bag into a directory (what the rule "
                                             "writes)")
    p.add_argument("bag", nargs="+", help=".bag, rosbag2 directory, .db3 or .mcap, a directory "
                                          "of split files, or the split files themselves")
    p.add_argument("out", help="output directory (replaced atomically)")
    p.add_argument("--config", help="config.yaml whose ingest section (and calibration rig) to "
                                    "use")
    p.add_argument("--rig", help="rig.yaml to check camera_info against (default: the "
                                 "--config's calibration; none: not checked)")
    p.add_argument("--require", action="append", metavar="STREAM",
                   help="a stream the bag must have (repeatable)")
    p.add_argument("--qa", metavar="PNG", help="also write the event-rate figure")
    p.set_defaults(func=_cmd_ingest)
