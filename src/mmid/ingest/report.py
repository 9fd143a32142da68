"""The ingest report (report.json) and ``mmid inspect``'s summary of a bag.

Every drop or repair is a ``Repairs`` entry: stream, topic, kind, the policy applied, how
many rows or messages it touched and the first position where it happened.
"""

from __future__ import annotations

from mmid.ingest.bagio import Bag
from mmid.ingest.streams import Plan

# What each repair kind means, written into the report next to the counts.
POLICY_DOC = {
    "duplicate_messages": "message byte-identical to one of the last 16 on its topic: "
                          "dropped (policies.duplicates)",
    "late_events": "events older than rows already written, beyond sort_window_us: dropped "
                   "(policies.late_events)",
    "late_samples": "IMU samples older than rows already written, beyond sort_window_us: "
                    "dropped (policies.late_events)",
    "out_of_sensor": "events with x >= width or y >= height: dropped (policies.out_of_sensor)",
    "evt3_orphans": "evt3 events before a time base / row / vector base (stream starts "
                    "mid-packet): dropped (policies.evt3_orphans)",
    "evt3_unknown_words": "evt3 words with undefined codes: skipped "
                          "(policies.evt3_unknown_words)",
    "libcaer_unknown_words": "libcaer_cmp words with undefined codes: skipped",
    "frame_stamps_backwards": "frames whose stamp is older than the previous one: the frame "
                              "table is sorted by stamp, the frames stay in arrival order "
                              "(policies.frame_stamps_backwards)",
    "imu_merge_outside_accel": "gyro samples outside the accel time span when merging split "
                               "IMU topics: dropped (policies.imu_merge_outside)",
    "empty_topic": "a mapped stream without messages or events: no data (policies.empty_topic)",
    "undecodable_messages": "frame, IMU or camera_info messages that do not decode (a corrupt "
                            "JPEG, a bad PNG or RVL, a message cut short): left out "
                            "(policies.undecodable)",
    "duplicate_stamps": "frames or IMU samples whose header stamp repeats an earlier one: "
                        "dropped (policies.duplicate_stamps)",
    "stream_gaps": "gaps longer than stream_checks.gap_periods nominal periods between "
                   "header stamps: counted, samples lost in the recording "
                   "(policies.stream_gaps)",
    "record_outliers": "header stamps further than stream_checks.record_bound_us from their "
                       "record time, against the stream's median lag (policies.record_outliers)",
    "clock_jumps": "the sensor's stamps jump against the record time and stay there "
                   "(policies.clock_jumps)",
    "camera_info_mismatch": "a camera_info that disagrees with the rig beyond "
                            "camera_info_tolerance (policies.camera_info_mismatch)",
    "ros1_indexed_in_memory": "a ROS 1 bag without a usable index, indexed in memory by "
                              "walking its chunks; what a cut-off last chunk lost is in the "
                              "position (policies.unindexed)",
}

# container notes that are repairs of the recording (listed with the repairs too)
REPAIR_NOTES = {"ros1_indexed_in_memory": "unindexed"}


def rate_hz(count: int, t0_us: int | None, t1_us: int | None) -> float | None:
    """Rows per second over the span (None for fewer than two rows or a zero span)."""
    if count < 2 or t0_us is None or t1_us is None or t1_us <= t0_us:
        return None
    return round((count - 1) * 1e6 / (t1_us - t0_us), 3)


class Repairs:
    """Counted repairs, keyed by (stream, topic, kind)."""

    def __init__(self) -> None:
        self.items: dict[tuple[str, str, str], dict] = {}
        self.firsts: dict[tuple[str, str], str] = {}

    def add(self, stream: str, topic: str, kind: str, policy: str, count: int,
            position: str | None) -> None:
        key = (stream, topic, kind)
        item = self.items.setdefault(key, {"stream": stream, "topic": topic, "kind": kind,
                                           "policy": policy, "count": 0,
                                           "first_position": position,
                                           "meaning": POLICY_DOC.get(kind, "")})
        item["count"] += int(count)

    def first(self, stream: str, topic: str, what: str, position: str) -> None:
        """Remember where ``what`` first happened (for counters summed later)."""
        self.firsts.setdefault((stream, what), position)

    def first_of(self, stream: str, what: str) -> str | None:
        return self.firsts.get((stream, what))

    def as_list(self) -> list[dict]:
        return [self.items[k] for k in sorted(self.items)]


def topic_table(b: Bag, plan: Plan) -> dict[str, dict]:
    """Per topic: type, messages, the stream it feeds (kind, stream, role), where its
    definition comes from, and why it is ignored where no stream takes it."""
    mapped = plan.topic_streams()
    out = {}
    for name, t in b.topics.items():
        kind, stream, role = mapped.get(name, (None, None, ""))
        row = {"type": t.msgtype, "messages": t.count, "kind": kind, "stream": stream,
               "definition": b.definitions.get(name)}
        if role:
            row["role"] = role
        if stream is None:
            row["ignored"] = b.unreadable.get(name, "no stream reads it")
        out[name] = row
    return out


def build_report(b: Bag, plan: Plan, per_topic: dict, streams: dict, repairs: Repairs,
                 opts: dict) -> dict:
    topics = topic_table(b, plan)
    for name, pt in per_topic.items():
        row = topics[name]
        f, la = pt["t_record_first_ns"], pt["t_record_last_ns"]
        row["read"] = pt["messages"]
        row["duplicates"] = pt["duplicates"]
        row["t_record_first_us"] = f // 1000 if f is not None else None
        row["t_record_last_us"] = la // 1000 if la is not None else None
        row["rate_hz"] = rate_hz(pt["messages"], row["t_record_first_us"],
                                 row["t_record_last_us"])
    for kind in ("events", "frames", "imu"):
        for info in streams[kind].values():
            faults = info.get("faults")
            if isinstance(faults, dict) and "topics" in info:  # split IMU: per role
                for role, topic in info["topics"].items():
                    topics[topic]["faults"] = faults[role]
                    topics[topic]["layout"] = info["layout"]
            elif faults is not None:
                topics[info["topic"]]["faults"] = faults
                topics[info["topic"]]["layout"] = info.get("layout") or info.get("encoding")
    ignored = sorted(t for t, r in topics.items() if r["stream"] is None)
    return {
        "bag": str(b.path),
        "format": b.format,
        "container": b.container(),
        "realsense_sdk_bag": b.is_realsense_sdk,
        "plan": plan.as_dict(),
        "topics": topics,
        "ignored_topics": ignored,
        "streams": streams,
        "repairs": repairs.as_list(),
        "policies": dict(opts["policies"]),
        "time_unit": "int64 µs, each sensor's own clock (header stamps / event times); "
                     "t_record is the bag's record time (host clock)",
    }


def inspect_summary(b: Bag, plan: Plan) -> dict:
    """Topics, types, counts, record-time span and rates, and the mapping ingest would use."""
    return {"bag": str(b.path), "format": b.format, "container": b.container(),
            "realsense_sdk_bag": b.is_realsense_sdk,
            "topics": topic_table(b, plan), "plan": plan.as_dict()}


def format_inspect(summary: dict) -> str:
    lines = [f"{summary['bag']} ({summary['format']})"]
    if summary.get("span"):
        s = summary["span"]
        lines.append(f"record time {s['start_ns']} .. {s['end_ns']} ns "
                     f"({s['duration_s']:.3f} s)")
    lines.append(f"{'topic':50s} {'type':42s} {'count':>8s} {'rate Hz':>9s}  stream")
    for name, row in summary["topics"].items():
        rate = row.get("rate_hz")
        rate_s = f"{rate:9.2f}" if rate else f"{'-':>9s}"
        stream = f"{row['kind']}:{row['stream']}" if row["stream"] else "(ignored)"
        if row.get("role"):
            stream += f" ({row['role']})"
        if row.get("layout"):
            stream += f" [{row['layout']}]"
        lines.append(f"{name:50s} {row['type']:42s} {row['messages']:8d} {rate_s}  {stream}")
    auto = summary["plan"].get("auto_events")
    if auto:
        lines.append(f"event streams named after their topic: {', '.join(auto)}")
    why = {n: r["ignored"] for n, r in summary["topics"].items()
           if r.get("ignored") and r["ignored"] != "no stream reads it"}
    if why:
        lines.append("ignored, cannot be read:")
        lines += [f"  {n}: {reason}" for n, reason in why.items()]
    container = summary.get("container") or {}
    for s in container.get("splits", []):
        gap = s["gap_ns"]
        text = "" if gap is None else (f", {gap / 1e6:.3f} ms after the previous file" if gap > 0
                                       else f", overlaps the previous file by {-gap / 1e6:.3f} ms")
        lines.append(f"file {s['file']}: {s['messages']} messages{text}")
    for note in container.get("notes", []):
        lines.append(f"note: {note['kind']}: {note['meaning']}"
                     + (f" ({note['stopped']})" if note.get("stopped") else ""))
    return "\n".join(lines)
