"""Opening recordings read-only: ROS 1 ``.bag``, rosbag2 directories, bare ``.db3``/``.mcap``.

rosbags' AnyReader opens the containers (ROS 1 chunks and index, sqlite3, mcap), lists the
connections and deserializes the few non-event messages; the project's typestore supplies
the event-camera types that bags without embedded definitions (real ROS 2 bags) lack. Raw
messages come from the mcap package for mcap files and from a lean loop over rosbags' ROS 1
chunk index for .bag files (rosbags' own iterator otherwise, e.g. sqlite3). Reader errors are
re-raised as BagError naming the file and, while iterating, the last good position.
"""

from __future__ import annotations

import contextlib
import heapq
import logging
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import yaml
from rosbags.highlevel import AnyReader

from mmid.errors import BagError
from mmid.rosmsgs import typestore

log = logging.getLogger(__name__)

# The RealSense SDK writes its own ROS 1 layout; its /file_version topic marks it.
REALSENSE_SDK_MARKER = "/file_version"


def resolve_bag(path: Path) -> Path:
    """The path rosbags should open for ``path``.

    Accepts a ROS 1 ``.bag`` file, a rosbag2 directory (with ``metadata.yaml``), a bare
    ``.db3`` or ``.mcap`` file, or a directory holding exactly one ``.bag`` (or, without
    metadata, exactly one ``.db3``/``.mcap``).
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    if path.is_file():
        if path.suffix not in (".bag", ".db3", ".mcap"):
            raise BagError(f"{path}: unknown recording format {path.suffix!r} "
                           "(expected .bag, .db3, .mcap or a rosbag2 directory)")
        return path
    if (path / "metadata.yaml").is_file():
        return path
    for pattern in ("*.bag", "*.mcap", "*.db3"):
        found = sorted(path.glob(pattern))
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise BagError(f"{path}: holds {len(found)} {pattern} files and no metadata.yaml; "
                           "name the one to read")
    raise BagError(f"{path}: no .bag, .db3, .mcap or metadata.yaml inside")


def bag_format(path: Path) -> str:
    """'ros1', 'rosbag2' (a directory), 'db3' or 'mcap'."""
    if path.is_dir():
        return "rosbag2"
    return {".bag": "ros1", ".db3": "db3", ".mcap": "mcap"}[path.suffix]


@dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str
    count: int


class Bag:
    """An open recording: its topics and a raw message stream."""

    def __init__(self, path: Path, reader: AnyReader) -> None:
        self.path = path
        self.reader = reader
        self.ros2 = reader.is2
        self.format = bag_format(path)
        topics: dict[str, Topic] = {}
        for c in reader.connections:
            prev = topics.get(c.topic)
            if prev is not None and prev.msgtype != c.msgtype:
                raise BagError(f"{path}: topic {c.topic} carries two types, {prev.msgtype} "
                               f"and {c.msgtype}")
            topics[c.topic] = Topic(c.topic, c.msgtype, (prev.count if prev else 0) + c.msgcount)
        self.topics = dict(sorted(topics.items()))

    @property
    def is_realsense_sdk(self) -> bool:
        return REALSENSE_SDK_MARKER in self.topics and any(
            t.startswith("/device_0/") for t in self.topics)

    def mcap_files(self) -> list[Path]:
        """The .mcap files of an mcap recording (bare file or rosbag2 directory), else []."""
        if self.format == "mcap":
            return [self.path]
        if self.format == "rosbag2":
            loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
            try:
                meta = yaml.load((self.path / "metadata.yaml").read_text(), Loader=loader)
                info = meta["rosbag2_bagfile_information"]
                if info.get("storage_identifier") == "mcap":
                    return [self.path / Path(f).name for f in info["relative_file_paths"]]
            except (OSError, KeyError, TypeError, yaml.YAMLError):
                return []  # rosbags opened it; let rosbags read it
        return []

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """(topic, record time ns, raw bytes) in record-time order, for ``topics``.

        mcap files are read with the mcap package, ROS 1 bags through rosbags' chunk index
        with a leaner per-message loop (both faster than the generic path); the rest through
        rosbags' iterator.
        """
        conns = [c for c in self.reader.connections if c.topic in topics]
        if not conns:
            return
        files = self.mcap_files()
        if files:
            it = self._mcap_messages(files, topics)
        elif self.format == "ros1" and _ros1_fast_ok(self.reader):
            it = _ros1_messages(self.reader.readers[0], conns)
        else:
            it = self._rosbags_messages(conns)
        n = 0
        last = None
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except Exception as exc:  # rosbags raises several kinds for damaged storage
                where = (f"after message {n} (record time {last} ns)" if n
                         else "before the first message")
                raise BagError(f"{self.path}: damaged or truncated recording, reading failed "
                               f"{where}: {type(exc).__name__}: {exc}") from exc
            topic, t, raw = item
            n += 1
            last = t
            yield topic, t, raw

    def _rosbags_messages(self, conns: list) -> Iterator[tuple[str, int, bytes]]:
        for conn, t, raw in self.reader.messages(connections=conns):
            yield conn.topic, t, raw

    @staticmethod
    def _mcap_messages(files: list[Path], topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        from mcap.reader import make_reader

        # a split recording's files follow each other in time
        for path in files:
            with open(path, "rb") as f:
                reader = make_reader(f)
                for _, channel, msg in reader.iter_messages(topics=sorted(topics),
                                                            log_time_order=True):
                    yield channel.topic, msg.log_time, msg.data

    def deserialize(self, raw: bytes, msgtype: str) -> object:
        return self.reader.deserialize(raw, msgtype)


@contextlib.contextmanager
def open_bag(path: Path) -> Iterator[Bag]:
    """Open a recording read-only (rosbags opens every storage read-only)."""
    real = resolve_bag(path)
    ros2 = real.suffix != ".bag"
    try:
        reader = AnyReader([real], default_typestore=typestore(ros2))
        reader.open()
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f"{real}: cannot open as a {bag_format(real)} recording "
                       f"(damaged, truncated or not a bag): {type(exc).__name__}: {exc}") from exc
    try:
        yield Bag(real, reader)
    finally:
        with contextlib.suppress(Exception):
            reader.close()


_U32 = struct.Struct("<I")


def _ros1_fast_ok(reader: AnyReader) -> bool:
    """Whether rosbags' ROS 1 reader exposes the index this loop uses (else the generic one)."""
    readers = getattr(reader, "readers", None)
    if not readers or len(readers) != 1:
        return False
    r1 = readers[0]
    return all(hasattr(r1, a) for a in ("indexes", "chunks", "bio", "connections"))


def _ros1_messages(r1: object, conns: list) -> Iterator[tuple[str, int, memoryview]]:
    """ROS 1 messages of ``conns`` in record-time order, from rosbags' parsed chunk index.

    rosbags parses every record header field by field; here a message record is located by
    the index, its header only checked for op=0x02, and the data handed out as a view into
    the decompressed chunk.
    """
    topic_of = {c.id: c.topic for c in conns}
    streams = [[(e, cid) for e in r1.indexes[cid]] for cid in topic_of]  # type: ignore[attr-defined]
    if len(streams) == 1:  # one connection: its index is already in time order
        (cid,) = topic_of
        entries = ((e, cid) for e in r1.indexes[cid])  # type: ignore[attr-defined]
    else:
        entries = heapq.merge(*streams, key=lambda item: item[0].time)
    chunk_pos, data, chunk = None, b"", memoryview(b"")
    unpack = _U32.unpack_from
    for entry, cid in entries:
        if entry.chunk_pos != chunk_pos:
            info = r1.chunks[entry.chunk_pos]  # type: ignore[attr-defined]
            r1.bio.seek(info.datapos)  # type: ignore[attr-defined]
            raw = r1.bio.read(info.datasize)  # type: ignore[attr-defined]
            if len(raw) != info.datasize:
                raise OSError(f"chunk at byte {info.datapos} is cut short")
            data = bytes(info.decompressor(raw))
            chunk = memoryview(data)
            chunk_pos = entry.chunk_pos
        off = entry.offset
        (hlen,) = unpack(data, off)
        if data.find(b"op=\x02", off + 4, off + 4 + hlen) < 0:
            raise OSError(f"no message record at chunk byte {off} (chunk at {chunk_pos})")
        start = off + 8 + hlen
        (dlen,) = unpack(data, start - 4)
        if start + dlen > len(data):
            raise OSError(f"message record at chunk byte {off} runs past its chunk")
        yield topic_of[cid], entry.time, chunk[start:start + dlen]
