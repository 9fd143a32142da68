"""Opening recordings read-only, whatever wrote them, as one ``Bag``.

A recording is a ROS 1 ``.bag`` (indexed or not; ``mmid.ingest.ros1``), a rosbag2
directory (``metadata.yaml`` versions 1-9, or none; sqlite3 or mcap storage;
``mmid.ingest.rosbag2``), a bare ``.db3`` or ``.mcap``, a directory of the split files of
one recording (``rosbag record --split``: ``NAME_0.bag``, ``NAME_1.bag``, ...), or a list of
such files. Its storage files are *sources* (``mmid.ingest.sources``), joined here in time
order: messages come out in record-time order (one file after the other, or merged where
two overlap), and the gaps and overlaps between files are reported.

Message definitions: the rig's types are always the project's own (``mmid.formats.rosmsgs``);
other types are read from the definitions the bag carries (ROS 1 connection headers,
rosbag2 ``ros2msg`` or ``ros2idl`` schemas). A topic whose type is neither known nor
carried, whose carried definition does not parse or whose serialization is not CDR is
*unreadable*: listed with the reason, and an error only where a stream needs it.

ROS 1 bags are read as runs (``ros1.MessageRun``). Reader errors are re-raised as BagError
naming the file and, while iterating, the last good position.
"""

from __future__ import annotations

import contextlib
import heapq
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.typesys.store import Typestore

from mmid.errors import BagCorrupt, BagError, BagIncomplete, BagUnsupported
from mmid.formats.rosmsgs import DefinitionError, bag_typestore, carried_types, typestore
from mmid.ingest import rosbag2
from mmid.ingest.ros1 import UNINDEXED_POLICIES, MessageRun, Ros1Source
from mmid.ingest.sources import Source, storage_of

log = logging.getLogger(__name__)

__all__ = ["Bag", "MessageRun", "Topic", "bag_format", "open_bag", "resolve_bag"]

# The RealSense SDK writes its own ROS 1 layout; its /file_version topic marks it.
REALSENSE_SDK_MARKER = "/file_version"
SUFFIXES = (".bag", ".db3", ".mcap")


@dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str
    count: int


@dataclass
class Recording:
    """Where a recording's files are and how they are stored (before opening them)."""

    path: Path  # what was named: a file, a directory, or the first of a list
    format: str  # 'ros1', 'rosbag2', 'db3' or 'mcap'
    storage: str  # 'ros1', 'sqlite3' or 'mcap'
    files: list[Path]
    metadata: rosbag2.Rosbag2Metadata | None = None


def _is_ros1_name(p: Path) -> bool:
    return p.suffix == ".bag" or p.name.endswith(".bag.active")


def resolve_bag(path: Path | list[Path] | tuple[Path, ...]) -> Recording:
    """What ``path`` holds: a recording file, a directory (rosbag2, or ROS 1 split files), or
    a list of the files of one recording."""
    if isinstance(path, list | tuple):
        files = [Path(p) for p in path]
        if len(files) == 1:
            return resolve_bag(files[0])
        if not files:
            raise BagIncomplete("an empty list of recording files")
        for f in files:
            if not f.is_file():
                raise BagIncomplete(f"{f}: no such file (one of the recording's files)")
        kinds = {storage_of(f) for f in files}
        if len(kinds) != 1 or None in kinds:
            raise BagUnsupported(f"{files[0]}: the listed files are not all bags of one kind "
                                 f"({', '.join(sorted(str(k) for k in kinds))})")
        kind = kinds.pop()
        fmt = "ros1" if kind == "ros1" else ("db3" if kind == "sqlite3" else "mcap")
        return Recording(files[0], fmt, str(kind), files)
    path = Path(path)
    if not path.exists():
        raise BagIncomplete(f"{path}: no such file or directory")
    if path.is_file():
        if _is_ros1_name(path):
            return Recording(path, "ros1", "ros1", [path])
        if path.suffix not in SUFFIXES:
            raise BagUnsupported(f"{path}: unknown recording format {path.suffix!r} "
                                 "(expected .bag, .db3, .mcap or a rosbag2 directory)")
        return Recording(path, bag_format(path), rosbag2.STORAGES[path.suffix], [path])
    if (path / rosbag2.METADATA).is_file():
        meta = rosbag2.read_metadata(path)
        return Recording(path, "rosbag2", meta.storage, meta.files, meta)
    bags = sorted((p for p in path.iterdir() if p.is_file() and _is_ros1_name(p)),
                  key=rosbag2.split_key)
    stores = rosbag2.storage_files(path)
    if bags and stores:
        raise BagUnsupported(f"{path}: holds ROS 1 bags and rosbag2 storage files; name the "
                             "one recording to read")
    if bags:
        return Recording(path, "ros1", "ros1", bags)
    if stores:
        meta = rosbag2.read_metadata(path)  # no metadata.yaml: inferred from the files
        return Recording(path, "rosbag2", meta.storage, meta.files, meta)
    raise BagIncomplete(f"{path}: no .bag, .db3, .mcap or metadata.yaml inside")


def bag_format(path: Path) -> str:
    """'ros1', 'rosbag2' (a directory), 'db3' or 'mcap'."""
    if path.is_dir():
        return "rosbag2"
    if path.name.endswith(".bag.active"):
        return "ros1"
    return {".bag": "ros1", ".db3": "db3", ".mcap": "mcap"}[path.suffix]


class Bag:
    """An open recording: its topics, which of them can be read, and a raw message stream."""

    def __init__(self, rec: Recording, sources: list[Source], notes: list[dict]) -> None:
        self.path = rec.files[0] if rec.format in ("db3", "mcap") or (
            rec.format == "ros1" and len(rec.files) == 1) else rec.path
        self.recording = rec
        self.format = rec.format
        self.ros2 = rec.storage != "ros1"
        # files in time order (ties: as named)
        order = sorted(range(len(sources)), key=lambda k: (
            sources[k].start_ns if sources[k].start_ns is not None else 1 << 62, k))
        self.sources = [sources[k] for k in order]
        self.notes = list(notes) + [n for s in self.sources for n in s.notes]
        topics: dict[str, Topic] = {}
        definitions: dict[str, tuple[str, str]] = {}
        serializations: dict[str, set[str]] = {}
        for s in self.sources:
            for c in s.connections:
                prev = topics.get(c.topic)
                if prev is not None and prev.msgtype != c.msgtype:
                    raise BagCorrupt(f"{self.path}: topic {c.topic} carries two types, "
                                     f"{prev.msgtype} and {c.msgtype}")
                topics[c.topic] = Topic(c.topic, c.msgtype, (prev.count if prev else 0) + c.count)
                # an empty text is no definition (rosbag2 records one where it had none)
                if c.definition_format and c.definition.strip() and c.topic not in definitions:
                    definitions[c.topic] = (c.definition_format, c.definition)
                serializations.setdefault(c.topic, set()).add(c.serialization)
        self.topics = dict(sorted(topics.items()))
        self.store, self.definitions, self.unreadable = _types(
            self.ros2, self.topics, definitions, serializations)
        self.splits = _splits(self.sources)
        self.overlapping = any(s["gap_ns"] is not None and s["gap_ns"] <= 0
                               for s in self.splits[1:])

    @property
    def start_time(self) -> int:
        starts = [s.start_ns for s in self.sources if s.start_ns is not None]
        return min(starts) if starts else 0

    @property
    def end_time(self) -> int:
        ends = [s.end_ns for s in self.sources if s.end_ns is not None]
        return max(ends) + 1 if ends else 0

    @property
    def is_realsense_sdk(self) -> bool:
        return REALSENSE_SDK_MARKER in self.topics and any(
            t.startswith("/device_0/") for t in self.topics)

    def container(self) -> dict:
        """How the recording was stored and read: for the ingest report."""
        rec = self.recording
        out: dict = {"format": rec.format, "storage": rec.storage,
                     "files": [s["file"] for s in self.splits]}
        if rec.metadata is not None:
            out["metadata_version"] = rec.metadata.version
            if rec.metadata.compression_mode:
                out["compression"] = f"{rec.metadata.compression_format} per " \
                                     f"{rec.metadata.compression_mode}"
        if len(self.splits) > 1:
            out["splits"] = self.splits
        out["notes"] = self.notes
        return out

    @property
    def has_runs(self) -> bool:
        """Whether ``message_runs`` can read this recording (ROS 1, files not overlapping)."""
        return (not self.ros2 and not self.overlapping
                and all(isinstance(s, Ros1Source) for s in self.sources))

    def message_runs(self, topics: set[str]) -> Iterator[MessageRun]:
        """The messages of ``topics`` as runs (see MessageRun), in record-time order; ROS 1."""
        def runs() -> Iterator[MessageRun]:
            for s in self.sources:
                yield from s.runs(topics)  # type: ignore[attr-defined]

        yield from self._guarded(runs(), lambda run: (len(run.times), int(run.times[-1])))

    def _guarded(self, it: Iterator, position: Callable) -> Iterator:
        """The items of ``it``; a reader error becomes a BagError naming the last good
        position (``position(item)``: messages in the item, record time of its last)."""
        n = 0
        last = None
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except BagError:
                raise
            except Exception as exc:  # the readers raise several kinds for damaged storage
                where = (f"after message {n} (record time {last} ns)" if n
                         else "before the first message")
                raise BagCorrupt(f"{self.path}: damaged or truncated recording, reading failed "
                                 f"{where}: {type(exc).__name__}: {exc}") from exc
            k, last = position(item)
            n += k
            yield item

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes | memoryview]]:
        """(topic, record time ns, raw bytes) in record-time order, for ``topics``: the files
        one after the other, merged by record time where they overlap."""
        if self.has_runs:
            for run in self.message_runs(topics):
                for j in range(len(run.times)):
                    yield run.topic, int(run.times[j]), run.raw(j)
            return
        if len(self.sources) == 1 or not self.overlapping:
            def chained() -> Iterator:
                for s in self.sources:
                    yield from s.messages(topics)
            it: Iterator = chained()
        else:
            # ties: the earlier file first (heapq.merge is stable across its inputs)
            it = heapq.merge(*(s.messages(topics) for s in self.sources), key=lambda m: m[1])
        yield from self._guarded(it, lambda item: (1, item[1]))

    def deserialize(self, raw: bytes | memoryview, msgtype: str) -> object:
        if self.ros2:
            return self.store.deserialize_cdr(raw, msgtype)
        return self.store.deserialize_ros1(raw, msgtype)

    def close(self) -> None:
        for s in self.sources:
            s.close()


def _types(ros2: bool, topics: dict[str, Topic], definitions: dict[str, tuple[str, str]],
           serializations: dict[str, set[str]]
           ) -> tuple[Typestore, dict[str, str], dict[str, str]]:
    """The typestore for a bag, where each topic's definition comes from ('known' or
    'carried <format>'), and the unreadable topics with the reason."""
    store = typestore(ros2)
    where: dict[str, str] = {}
    unreadable: dict[str, str] = {}
    extra: dict = {}
    for name, t in topics.items():
        sers = serializations.get(name, set())
        want = "cdr" if ros2 else "ros1"
        if sers - {want}:
            unreadable[name] = (f"serialization {', '.join(sorted(sers - {want}))!r} is not "
                                f"{'CDR' if ros2 else 'ROS 1'}")
            continue
        if t.msgtype in store.fielddefs:
            where[name] = "known"
            continue
        fmt, text = definitions.get(name, ("", ""))
        if not fmt:
            unreadable[name] = (f"type {t.msgtype} is not known and the recording carries no "
                                "definition of it")
            continue
        try:
            types = carried_types(fmt, text, t.msgtype)
        except DefinitionError as exc:
            unreadable[name] = f"its carried {fmt} definition of {t.msgtype} does not parse: {exc}"
            continue
        extra.update({k: v for k, v in types.items() if k not in store.fielddefs})
        where[name] = f"carried {fmt}"
    if extra:
        store = bag_typestore(ros2)
        try:
            store.register(extra)
        except Exception as exc:  # two carried definitions that disagree
            for name, src in list(where.items()):
                if src != "known":
                    where.pop(name)
                    unreadable[name] = f"its carried definitions conflict: {exc}"
            store = typestore(ros2)
    return store, where, unreadable


def _splits(sources: list[Source]) -> list[dict]:
    """Per file: its span and messages, and the gap (negative: overlap) after the previous."""
    out = []
    prev_end = None
    for s in sources:
        n = sum(c.count for c in s.connections)
        row = {"file": str(s.path), "messages": n, "start_ns": s.start_ns, "end_ns": s.end_ns,
               "gap_ns": None}
        if prev_end is not None and s.start_ns is not None:
            row["gap_ns"] = int(s.start_ns - prev_end)
        if s.end_ns is not None:
            prev_end = s.end_ns if prev_end is None else max(prev_end, s.end_ns)
        out.append(row)
    return out


@contextlib.contextmanager
def open_bag(path: Path | list[Path], unindexed: str = "repair") -> Iterator[Bag]:
    """Open a recording read-only (every reader opens its files read-only)."""
    if unindexed not in UNINDEXED_POLICIES:
        raise ValueError(f"unindexed policy {unindexed!r} not in {UNINDEXED_POLICIES}")
    rec = resolve_bag(path)
    notes = list(rec.metadata.notes) if rec.metadata is not None else []
    sources: list[Source] = []
    unzipped = None
    files = rec.files
    zstd_messages = False
    if rec.metadata is not None and rec.metadata.compression_mode == "file":
        unzipped = rosbag2.Unzipped(files)
        files = unzipped.files
    elif rec.metadata is not None and rec.metadata.compression_mode == "message":
        zstd_messages = True
    try:
        for f in files:
            try:
                if rec.storage == "ros1":
                    sources.append(Ros1Source(f, unindexed))
                else:
                    sources.append(rosbag2.open_storage(f, rec.storage, zstd_messages))
            except BagError:
                raise
            except Exception as exc:
                raise BagCorrupt(f"{f}: cannot open as a {bag_format(f)} recording "
                                 f"(damaged, truncated or not a bag): {type(exc).__name__}: "
                                 f"{exc}") from exc
        bag = Bag(rec, sources, notes)
    except BaseException:
        for s in sources:
            s.close()
        if unzipped is not None:
            unzipped.close()
        raise
    try:
        yield bag
    finally:
        bag.close()
        if unzipped is not None:
            unzipped.close()
