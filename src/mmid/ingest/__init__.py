"""ingest: raw bags (ROS 1 .bag, ROS 2 .db3 / .mcap) to columnar intermediates.

``run_ingest(bag, out_dir, options)`` writes ``work/{rec}/ingest/`` (docs/ARCHITECTURE.md):
time-sorted events per camera (zstd Parquet + time index), external triggers apart, IMU
tables, frames (.npy + index table), camera_info and report.json.
``inspect_bag(bag, options)`` summarises a bag and the stream mapping ingest would use.
CLI: ``mmid inspect BAG`` and ``mmid ingest BAG OUT [--config config.yaml]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mmid.ingest.bagio import open_bag
from mmid.ingest.pipeline import default_options, resolve_ambiguous_streams, run_ingest
from mmid.ingest.qa import plot_event_rate
from mmid.ingest.report import format_inspect, inspect_summary
from mmid.ingest.streams import merge_topics, plan_streams

__all__ = ["add_cli", "default_options", "inspect_bag", "merge_topics", "plot_event_rate",
           "run_ingest"]


def inspect_bag(bag: Path, options: dict | None = None) -> dict:
    """Topics (type, count, rate over the bag's span), the record-time span, and the plan."""
    opts = default_options(options)
    with open_bag(Path(bag)) as b:
        topics = {t: info.msgtype for t, info in b.topics.items()}
        plan = plan_streams(topics, opts["topics"], str(b.path))
        resolve_ambiguous_streams(b, plan)
        summary = inspect_summary(b, plan)
        start, end = b.reader.start_time, b.reader.end_time
        if b.topics and end > start:
            dur = (end - start) / 1e9
            summary["span"] = {"start_ns": start, "end_ns": end, "duration_s": dur}
            for row in summary["topics"].values():
                row["rate_hz"] = round(row["messages"] / dur, 3) if row["messages"] > 1 else None
        return summary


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
    from mmid.formats.files import dumps_json

    summary = inspect_bag(Path(args.bag), _options_from(args))
    print(dumps_json(summary) if args.json else format_inspect(summary))
    return 0


def _cmd_ingest(args: argparse.Namespace) -> int:
    out = Path(args.out)
    report = run_ingest(Path(args.bag), out, _options_from(args))
    if args.qa:
        plot_event_rate(out, Path(args.qa))
    for kind, streams in report["streams"].items():
        for name, info in streams.items():
            print(f"{kind:12s} {name:24s} {info.get('count', '')}")
    for r in report["repairs"]:
        print(f"repair: {r['stream']} {r['kind']} x{r['count']} ({r['policy']})")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("inspect", help="list a bag's topics and the stream mapping")
    p.add_argument("bag", help=".bag, rosbag2 directory, .db3 or .mcap")
    p.add_argument("--config", help="config.yaml whose ingest section to use")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_cmd_inspect, require=None)
    p = subparsers.add_parser("ingest", help="ingest one bag into a directory (what the rule "
                                             "writes)")
    p.add_argument("bag", help=".bag, rosbag2 directory, .db3 or .mcap")
    p.add_argument("out", help="output directory (replaced atomically)")
    p.add_argument("--config", help="config.yaml whose ingest section to use")
    p.add_argument("--require", action="append", metavar="STREAM",
                   help="a stream the bag must have (repeatable)")
    p.add_argument("--qa", metavar="PNG", help="also write the event-rate figure")
    p.set_defaults(func=_cmd_ingest)
