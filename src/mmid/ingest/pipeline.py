"""The ingest run: one pass over a bag's messages, each routed to its stream's handler.

Handlers stream: events are decoded in batches of consecutive messages and handed to the
sorting Parquet writer (``mmid.ingest.events``), frames are written one at a time into a
``.npy`` sized from the topic's message count or, recorded compressed, kept as recorded
(``mmid.ingest.frames``), IMU samples are sorted and written in chunks (``mmid.ingest.imu``).
Every repair and every stream fault is counted by a ``Repairs`` record that ends up in
report.json; camera_info is checked against the rig (``mmid.ingest.rigcheck``) where one is
given.

ROS 1 bags are read as runs (``bagio.MessageRun``: a chunk's consecutive messages of one
topic): an event-array run whose messages repeat no recent one goes to its handler whole,
which batches it exactly as it would batch the messages one by one; everything else goes
message by message, in the same order, so the results, the report and the errors are those
of the one-by-one loop (tests/ingest/test_ingest_runs.py compares the two).
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import logging
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numba
import numpy as np
import yaml

from mmid.errors import BagCorrupt, BagIncomplete
from mmid.formats.files import atomic_path, write_json
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.rosmsgs import EVENT_ARRAY_TYPES
from mmid.ingest import decoders as dec
from mmid.ingest.bagio import Bag, MessageRun, open_bag
from mmid.ingest.events import EventHandler
from mmid.ingest.frames import DEPTH_STREAMS, FrameHandler, camera_info_json
from mmid.ingest.imu import ImuHandler, SplitImuHandler
from mmid.ingest.report import REPAIR_NOTES, Repairs
from mmid.ingest.streams import (
    AMBIGUOUS_EVENT_TOPICS,
    Plan,
    camera_of_packets,
    merge_topics,
    plan_streams,
    resolve_ambiguous,
)
from mmid.progress import Phases, Progress

if TYPE_CHECKING:  # mmid.rig (and OpenCV) only where a rig is given
    from mmid.rig import Rig

log = logging.getLogger(__name__)

DUPLICATE_MEMORY = 16  # recent messages per topic a duplicate is looked for among
DUPLICATE_BYTES = 8 << 20  # ... holding at most this many bytes of them
RUN_MIN = 4  # shorter ROS 1 runs (topics interleaved in a chunk) go message by message


@functools.cache
def _section_schema() -> dict:
    from mmid.config import SCHEMA_DIR

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the C loader: ~50x faster
    schema = yaml.load((SCHEMA_DIR / "config" / "ingest.schema.yaml").read_text(),
                       Loader=loader)
    schema.setdefault("type", "object")
    return schema


def default_options(options: dict | None = None) -> dict:
    """``options`` (a config["ingest"] section, possibly partial) with schema defaults filled.

    A ``topics`` mapping given there is merged onto the drivers' defaults per stream (a
    stream listed replaces its candidates; ``[]`` switches it off), so a recording's
    overrides need only name what differs.
    """
    from mmid.config import validate

    opts = validate(dict(options or {}), _section_schema(), "ingest options")
    defaults = _section_schema()["properties"]["topics"]["default"]
    opts["topics"] = merge_topics(defaults, opts["topics"])
    return opts


# ---------------------------------------------------------------------------------------------
# the run

def run_ingest(bag: Path | list[Path], out_dir: Path, options: dict,
               rig: Path | None = None) -> dict:
    """Ingest one recording into ``out_dir`` (docs/ARCHITECTURE.md, "ingest"); returns the report.

    ``bag`` is a recording (file or directory) or the list of its split files. ``options`` is
    the validated ``config["ingest"]`` section (missing keys get the schema's defaults);
    ``rig`` the rig description camera_info is checked against (none: not checked). The
    directory is built in a temporary sibling and renamed into place, so a
    failed run leaves nothing behind.
    """
    opts = default_options(options)
    out_dir = Path(out_dir)
    src = [Path(p) for p in bag] if isinstance(bag, list | tuple) else Path(bag)
    rig_model = None
    if rig is not None:
        from mmid.rig import load_rig

        rig_model = load_rig(rig)
    with open_bag(src, opts["policies"]["unindexed"]) as b, atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        report = _ingest(b, tmp, opts, rig_model, rig)
        write_json(IngestLayout(tmp).report, report)
    return report


def _ingest(b: Bag, out: Path, opts: dict, rig: Rig | None = None,
            rig_path: Path | None = None) -> dict:
    topics = {t: info.msgtype for t, info in b.topics.items()}
    plan = plan_streams(topics, opts["topics"], str(b.path), b.unreadable)
    resolve_ambiguous_streams(b, plan)
    _check_required(b, plan, opts)
    repairs = Repairs()
    for note in b.notes:
        if note["kind"] in REPAIR_NOTES:
            repairs.add("recording", note["file"], note["kind"],
                        opts["policies"][REPAIR_NOTES[note["kind"]]], 1,
                        note.get("stopped") or note["file"])
    # two writer threads: two cameras compress in parallel; each writer keeps its own order
    executor = cf.ThreadPoolExecutor(max_workers=2, thread_name_prefix="parquet")
    # compressed frames decode on their own two threads (mmid.ingest.frames)
    decoder = cf.ThreadPoolExecutor(max_workers=2, thread_name_prefix="decode")
    handlers: dict[str, object] = {}
    split: dict[str, SplitImuHandler] = {}
    infos: dict[str, object] = {}
    depth_units: dict[str, float] = {}
    try:
        for name, topic in plan.events.items():
            handlers[topic] = EventHandler(name, topic, topics[topic], b, out, opts, executor,
                                           repairs)
        for name, topic in plan.frames.items():
            handlers[topic] = FrameHandler(name, topic, topics[topic], b.topics[topic].count,
                                           b, out, opts, repairs, decoder)
        for name, topic in plan.imu.items():
            handlers[topic] = ImuHandler(name, topic, topics[topic], b, out, opts, executor,
                                         repairs)
        for name, pair in plan.imu_split.items():
            h = SplitImuHandler(name, pair, b, out, opts, repairs)
            IngestLayout(out).imu_dir.mkdir(parents=True, exist_ok=True)
            for t in pair.values():
                split[t] = h
        info_topics = {t: n for n, t in plan.camera_info.items()}
        unit_topics = {t: n for n, t in plan.depth_units.items()}
        wanted = set(handlers) | set(split) | set(info_topics) | set(unit_topics)
        per_topic = _read(b, wanted, handlers, split, info_topics, unit_topics, infos,
                          depth_units, opts, repairs)
        streams: dict[str, dict] = {"events": {}, "frames": {}, "imu": {}, "camera_info": {}}
        # closing a stream waits for its worker threads and writes its last tables
        closing = Phases()
        for h in handlers.values():
            info = h.close()  # type: ignore[attr-defined]
            streams[info["kind"]][h.name] = info  # type: ignore[attr-defined]
            closing.mark(h.name)  # type: ignore[attr-defined]
        for h in dict.fromkeys(split.values()):
            streams["imu"][h.name] = h.close()
            closing.mark(h.name)
        closing.log_totals(f"ingest {b.path.name}, closing the streams", logger=log)
    finally:
        decoder.shutdown(wait=True, cancel_futures=True)
        executor.shutdown(wait=True)
    _check_empty(b, plan, streams, opts, repairs)
    for name, info in infos.items():
        if name in plan.depth_units or name in DEPTH_STREAMS:
            converted = streams["frames"].get(name, {}).get("depth_scale_m")
            info["depth_scale_m"] = converted or depth_units.get(name, opts["depth_scale_m"])
        write_json(IngestLayout(out).camera_info(name), info)
        streams["camera_info"][name] = {"topic": plan.camera_info[name],
                                        "width": info["width"], "height": info["height"]}
    check = _check_camera_infos(b, plan, infos, rig, rig_path, opts, repairs)
    from mmid.ingest.report import build_report

    report = build_report(b, plan, per_topic, streams, repairs, opts)
    report["camera_info_check"] = check
    return report


def _check_camera_infos(b: Bag, plan: Plan, infos: dict, rig: Rig | None,
                        rig_path: Path | None, opts: dict, repairs: Repairs) -> dict:
    """camera_info against the rig (mmid.ingest.rigcheck), by policies.camera_info_mismatch."""
    policy = opts["policies"]["camera_info_mismatch"]
    if rig is None:
        return {"rig": None, "policy": policy, "result": "not checked: no rig given"}
    from mmid.ingest.rigcheck import check_camera_infos

    streams = check_camera_infos(infos, rig, opts["camera_info_tolerance"])
    bad = {s: r for s, r in streams.items() if not r["ok"]}
    for stream, r in bad.items():
        where = f"{b.path}: topic {plan.camera_info[stream]}"
        text = f"{where}: camera_info disagrees with {rig_path} ({r['rig_camera']}): " + \
            "; ".join(r["mismatches"])
        if policy == "error":
            raise BagCorrupt(text)
        repairs.add(stream, plan.camera_info[stream], "camera_info_mismatch", policy, 1, text)
        log.warning(text)
    result = ("no camera_info to check" if not streams else
              "every camera_info agrees with the rig" if not bad else
              f"{len(bad)} camera_info disagree with the rig ({policy})")
    return {"rig": str(rig_path), "policy": policy, "result": result, "streams": streams}


def _read(b: Bag, wanted: set[str], handlers: dict, split: dict, info_topics: dict,
          unit_topics: dict, infos: dict, depth_units: dict, opts: dict,
          repairs: Repairs) -> dict:
    # per topic: [messages, duplicates, first record ns, last record ns] (a list: hot loop)
    counts = {t: [0, 0, None, None] for t in wanted}
    recent = {t: RecentMessages() for t in wanted}
    total = sum(b.topics[t].count for t in wanted)
    progress = Progress(f"ingest {b.path.name}", total=total, logger=log)
    # the main thread's time in each stream's handler; the rest is reading the bag and the
    # duplicate checks (decoding compressed frames and writing Parquet run on worker threads).
    # Event messages one at a time (not in ROS 1 runs) are not timed: two clock reads would
    # add 4 % to a packet's few microseconds, so they count in the rest.
    phases = Phases()
    untimed = {t for t, h in handlers.items() if getattr(h, "takes_runs", False)}
    dup_policy = opts["policies"]["duplicates"]
    since = [0]

    def one(topic: str, t_rec: int, raw: bytes | memoryview) -> None:
        pt = counts[topic]
        i = pt[0]
        pt[0] = i + 1
        if pt[2] is None:
            pt[2] = t_rec
        pt[3] = t_rec
        since[0] += 1
        if since[0] == 256:
            progress.update(since[0])
            since[0] = 0
        if recent[topic].seen(raw):
            where = f"{b.path}: topic {topic}: message {i} (record time {t_rec} ns)"
            if dup_policy == "error":
                raise BagCorrupt(f"{where}: duplicate of a recent message on the topic")
            pt[1] += 1
            name = _stream_of(topic, handlers, split, info_topics, unit_topics)
            repairs.add(name, topic, "duplicate_messages", dup_policy, 1, where)
            return
        h = handlers.get(topic)
        if h is not None:
            if topic in untimed:
                h.feed(raw, t_rec, i)
                return
            phases.start()
            h.feed(raw, t_rec, i)
            phases.mark(h.name)
        elif topic in split:
            phases.start()
            split[topic].feed(topic, raw, t_rec, i)
            phases.mark(split[topic].name)
        elif topic in info_topics:
            name = info_topics[topic]
            if name not in infos:
                info = _small(b, topic, raw, t_rec, i, name, opts, repairs, camera_info_json)
                if info is not None:
                    infos[name] = info
        elif topic in unit_topics:
            unit = _small(b, topic, raw, t_rec, i, unit_topics[topic], opts, repairs,
                          lambda m: float(f"{float(m.data):.7g}"))
            if unit is not None:
                depth_units.setdefault(unit_topics[topic], unit)

    if b.has_runs:
        # ROS 1: event-array runs go to their handler whole (nothing per message in Python)
        # when none of their messages repeats a recent one; anything else message by message,
        # in the same order, so results and errors are those of the one-by-one loop
        for run in b.message_runs(wanted):
            topic = run.topic
            h = handlers.get(topic)
            n = len(run.times)
            if (n >= RUN_MIN and getattr(h, "takes_runs", False)
                    and recent[topic].take_run(run)):
                pt = counts[topic]
                i0 = pt[0]
                pt[0] = i0 + n
                if pt[2] is None:
                    pt[2] = int(run.times[0])
                pt[3] = int(run.times[-1])
                progress.update(n)
                phases.start()
                h.feed_run(run, i0)  # type: ignore[union-attr]
                phases.mark(h.name)  # type: ignore[union-attr]
            else:
                for j in range(n):
                    one(topic, int(run.times[j]), run.raw(j))
    else:
        for topic, t_rec, raw in b.messages(wanted):
            one(topic, t_rec, raw)
    progress.update(since[0])
    per_topic = {t: {"messages": c[0], "duplicates": c[1], "t_record_first_ns": c[2],
                     "t_record_last_ns": c[3]} for t, c in counts.items()}
    progress.close()
    phases.log_totals(f"ingest {b.path.name}, the message loop on the main thread (the rest: "
                      "reading, duplicate checks, event messages outside runs)", logger=log)
    return per_topic


def _small(b: Bag, topic: str, raw: bytes | memoryview, t_rec: int, i: int, stream: str,
           opts: dict, repairs: Repairs, read: Callable[[object], object]) -> object | None:
    """A camera_info or depth-unit message read, or None where it does not decode (skipped
    and counted by policies.undecodable, or refused)."""
    try:
        return read(b.deserialize(raw, b.topics[topic].msgtype))
    except Exception as exc:  # a message cut short or damaged: rosbags raises many kinds
        where = f"{b.path}: topic {topic}: message {i} (record time {t_rec} ns)"
        what = f"not a valid {b.topics[topic].msgtype}: {type(exc).__name__}: {exc}"
        if opts["policies"]["undecodable"] == "error":
            raise BagCorrupt(f"{where}: {what}") from None
        repairs.add(stream, topic, "undecodable_messages", "skip", 1, where)
        return None


def _stream_of(topic: str, handlers: dict, split: dict, info_topics: dict,
               unit_topics: dict) -> str:
    if topic in handlers:
        return handlers[topic].name
    if topic in split:
        return split[topic].name
    return info_topics.get(topic) or unit_topics.get(topic) or topic


class RecentMessages:
    """The last messages of one topic, to recognise a byte-identical re-sent message.

    Holds at most DUPLICATE_MEMORY messages and DUPLICATE_BYTES bytes (always the last one),
    so big frames are compared with the previous frame only.
    """

    def __init__(self) -> None:
        self.by_key: dict[tuple, bytes] = {}  # insertion ordered: oldest first
        self.held = 0

    @staticmethod
    def _key(raw: bytes | memoryview) -> tuple:
        # a cheap key (size and the first/last bytes); full bytes compared on a key match only
        n = len(raw)
        if n <= 256:  # small: the bytes are the key
            return (n, bytes(raw))
        return (n, bytes(raw[:64]), bytes(raw[-64:]))

    def seen(self, raw: bytes | memoryview) -> bool:
        n = len(raw)
        key = self._key(raw)
        by_key = self.by_key
        prev = by_key.get(key)
        if prev is not None:
            if n <= 256 or prev == raw:
                return True
            del by_key[key]  # same key, other bytes: the newer message replaces it
            self.held -= n
        by_key[key] = raw
        self.held += n
        while len(by_key) > 1 and (len(by_key) > DUPLICATE_MEMORY
                                   or self.held > DUPLICATE_BYTES):
            old = next(iter(by_key))
            del by_key[old]
            self.held -= old[0]
        return False

    def take_run(self, run: MessageRun) -> bool:
        """True when no message of ``run`` has the key of a message held before it, so none
        is a duplicate; the run's messages are then held as seen() one by one would leave
        them. False (nothing changed): the caller checks the run message by message.

        The messages held before message j are among the DUPLICATE_MEMORY messages before
        it, so j is compared with those: the keys held now for the run's first ones, a
        compiled hash of the keys within the run (a hash match only sends the run down the
        exact path).
        """
        n = len(run.times)
        if _repeats_within(np.frombuffer(run.data, dtype=np.uint8), run.starts, run.ends,
                           DUPLICATE_MEMORY):
            return False
        sizes = {k[0] for k in self.by_key}  # a key starts with the size: most runs stop here
        for j in range(min(n, DUPLICATE_MEMORY)):
            if int(run.ends[j] - run.starts[j]) in sizes and self._key(run.raw(j)) in self.by_key:
                return False
        if n >= DUPLICATE_MEMORY:  # what is held then comes from the run alone
            self.by_key.clear()
            self.held = 0
        for j in range(max(0, n - DUPLICATE_MEMORY), n):
            self.seen(run.raw(j))
        return True


@numba.njit(cache=True, nogil=True)
def _repeats_within(buf, starts, ends, window):  # pragma: no cover
    """Whether two messages at most ``window`` apart have the same hash of (size, first 16
    and last 16 bytes): a function of RecentMessages' key (size, first and last 64 bytes),
    so equal keys always match; a match of different keys only costs the exact path."""
    n = starts.shape[0]
    h = np.empty(n, dtype=np.uint64)
    for j in range(n):
        a = starts[j]
        e = ends[j]
        size = e - a
        v = np.uint64(size) * np.uint64(0x9E3779B97F4A7C15)
        k = min(size, 16)
        for q in range(k):
            v = v * np.uint64(31) + np.uint64(buf[a + q]) + (np.uint64(buf[e - k + q]) << 8)
        h[j] = v
        for q in range(max(0, j - window), j):
            if h[q] == v:
                return True
    return False


def resolve_ambiguous_streams(b: Bag, plan: Plan) -> None:
    """Name streams on a topic several drivers share after their first message's encoding
    and sensor size (libcaer_driver's DAVIS and metavision_driver's EVK4 both publish
    /event_camera/events)."""
    seen: dict[str, str | None] = {}
    for topic in plan.events.values():
        if topic not in AMBIGUOUS_EVENT_TOPICS or b.topics[topic].msgtype in EVENT_ARRAY_TYPES:
            continue
        it = b.messages({topic})
        try:
            _, _, raw = next(it)
            h = dec.parse_packet(raw, b.ros2)
            seen[topic] = camera_of_packets(h.encoding, h.width, h.height)
        except (StopIteration, dec.DecodeError):
            seen[topic] = None  # no message, or a bad one the run itself reports
        finally:
            it.close()
    for change in resolve_ambiguous(plan, seen):
        log.info("%s: stream renamed after its messages, %s", b.path, change)


def _check_required(b: Bag, plan: Plan, opts: dict) -> None:
    have = set(plan.events) | set(plan.frames) | set(plan.imu) | set(plan.imu_split)
    for stream in opts["required_streams"]:
        if stream in have:
            continue
        tried = []
        for kind in ("events", "frames", "imu", "imu_split"):
            for cand in (opts["topics"].get(kind) or {}).get(stream, []) or []:
                tried.append(" + ".join(cand.values()) if isinstance(cand, dict) else cand)
        raise BagIncomplete(f"{b.path}: required stream {stream!r} missing: none of its topics "
                       f"({', '.join(tried) or 'none configured'}) is in the bag")


def _check_empty(b: Bag, plan: Plan, streams: dict, opts: dict, repairs: Repairs) -> None:
    for kind in ("events", "frames", "imu"):
        for name, info in streams[kind].items():
            if info["count"]:
                continue
            topic = info.get("topic") or info.get("topics")
            what = "no events" if kind == "events" else "no samples"
            msg = f"{b.path}: topic {topic}: stream {name!r} is empty ({what})"
            if name in opts["required_streams"] or opts["policies"]["empty_topic"] == "error":
                raise BagIncomplete(msg)
            repairs.add(name, str(topic), "empty_topic", "warn", 1, msg)
            log.warning(msg)
