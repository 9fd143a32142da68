"""ingest: raw bags (ROS 1 .bag, ROS 2 .db3 / .mcap) to columnar intermediates.

``run_ingest(bag, out_dir, options)`` writes ``work/{rec}/ingest/`` (docs/ARCHITECTURE.md):
time-sorted events per camera (zstd Parquet + time index), external triggers apart, IMU
tables, frames (a decoded .npy stack, or a compressed stream as recorded; an index table),
camera_info and report.json.
``inspect_bag(bag, options)`` summarises a bag and the stream mapping ingest would use.
CLI: ``mmid inspect BAG`` and ``mmid ingest BAG OUT [--config config.yaml]``.
"""

from __future__ import annotations

from pathlib import Path

from mmid.ingest.bagio import open_bag
from mmid.ingest.layouts import stream_layouts
from mmid.ingest.pipeline import default_options, resolve_ambiguous_streams, run_ingest
from mmid.ingest.qa import plot_event_rate
from mmid.ingest.report import format_inspect, inspect_summary
from mmid.ingest.stage import recording_options, run_ingest_rule
from mmid.ingest.streams import merge_topics, plan_streams

__all__ = ["format_inspect", "default_options", "inspect_bag", "merge_topics", "plot_event_rate",
           "recording_options", "run_ingest", "run_ingest_rule"]


def inspect_bag(bag: Path | list[Path], options: dict | None = None) -> dict:
    """Topics (type, count, rate over the bag's span, which are unreadable and why), the
    record-time span, the container and the plan."""
    opts = default_options(options)
    src = [Path(p) for p in bag] if isinstance(bag, list | tuple) else Path(bag)
    with open_bag(src, opts["policies"]["unindexed"]) as b:
        topics = {t: info.msgtype for t, info in b.topics.items()}
        plan = plan_streams(topics, opts["topics"], str(b.path), b.unreadable)
        resolve_ambiguous_streams(b, plan)
        summary = inspect_summary(b, plan)
        for topic, layout in stream_layouts(b, plan).items():
            summary["topics"][topic]["layout"] = layout
        start, end = b.start_time, b.end_time
        if b.topics and end > start:
            dur = (end - start) / 1e9
            summary["span"] = {"start_ns": start, "end_ns": end, "duration_s": dur}
            for row in summary["topics"].values():
                row["rate_hz"] = round(row["messages"] / dur, 3) if row["messages"] > 1 else None
        return summary
