"""Opening recordings read-only: ROS 1 ``.bag``, rosbag2 directories, bare ``.db3``/``.mcap``.

rosbags' AnyReader opens the containers (ROS 1 chunks and index, sqlite3, mcap), lists the
connections and deserializes the few non-event messages; the project's typestore supplies
the event-camera types that bags without embedded definitions (real ROS 2 bags) lack. Raw
messages come from the mcap package for mcap files, from rosbags' own iterator for sqlite3,
and for ROS 1 .bag files from a chunk-at-a-time reader: the message index is read into numpy
arrays (rosbags builds a Python object per message), and each decompressed chunk's records
are located and checked by one compiled pass, which hands out *runs*: consecutive messages
of one topic in one chunk, as offsets into the chunk (``MessageRun``), so per-message work
can stay out of Python. Reader errors are re-raised as BagError naming the file and, while
iterating, the last good position.
"""

from __future__ import annotations

import contextlib
import logging
import mmap
import struct
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as ReaderError1
from rosbags.rosbag1.reader import IndexData, decompressors

from mmid.errors import BagCorrupt, BagError, BagIncomplete, BagUnsupported
from mmid.formats.rosmsgs import typestore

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
        raise BagIncomplete(f"{path}: no such file or directory")
    if path.is_file():
        if path.suffix not in (".bag", ".db3", ".mcap"):
            raise BagUnsupported(f"{path}: unknown recording format {path.suffix!r} "
                           "(expected .bag, .db3, .mcap or a rosbag2 directory)")
        return path
    if (path / "metadata.yaml").is_file():
        return path
    for pattern in ("*.bag", "*.mcap", "*.db3"):
        found = sorted(path.glob(pattern))
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise BagUnsupported(f"{path}: holds {len(found)} {pattern} files and no metadata.yaml; "
                           "name the one to read")
    raise BagIncomplete(f"{path}: no .bag, .db3, .mcap or metadata.yaml inside")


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


class MessageRun(NamedTuple):
    """Consecutive messages of one topic stored in one ROS 1 chunk, in record-time order."""

    topic: str
    times: np.ndarray  # record time, ns (int64)
    data: bytes | memoryview  # the decompressed chunk
    starts: np.ndarray  # message j is data[starts[j]:ends[j]] (int64)
    ends: np.ndarray

    def raw(self, j: int) -> memoryview:
        return memoryview(self.data)[int(self.starts[j]):int(self.ends[j])]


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
                raise BagCorrupt(f"{path}: topic {c.topic} carries two types, {prev.msgtype} "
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

    @property
    def has_runs(self) -> bool:
        """Whether ``message_runs`` can read this recording (a ROS 1 bag)."""
        readers = getattr(self.reader, "readers", None)
        return (self.format == "ros1" and readers is not None and len(readers) == 1
                and isinstance(readers[0], LeanRos1Reader))

    def message_runs(self, topics: set[str]) -> Iterator[MessageRun]:
        """The messages of ``topics`` as runs (see MessageRun), in record-time order; ROS 1."""
        conns = [c for c in self.reader.connections if c.topic in topics]
        if not conns:
            return
        yield from self._guarded(_ros1_runs(self.reader.readers[0], conns),
                                 lambda run: (len(run.times), int(run.times[-1])))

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
            except Exception as exc:  # rosbags raises several kinds for damaged storage
                where = (f"after message {n} (record time {last} ns)" if n
                         else "before the first message")
                raise BagCorrupt(f"{self.path}: damaged or truncated recording, reading failed "
                               f"{where}: {type(exc).__name__}: {exc}") from exc
            k, last = position(item)
            n += k
            yield item

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes | memoryview]]:
        """(topic, record time ns, raw bytes) in record-time order, for ``topics``.

        mcap files are read with the mcap package, ROS 1 bags chunk by chunk (both faster
        than the generic path); the rest through rosbags' iterator.
        """
        if self.has_runs:
            for run in self.message_runs(topics):
                for j in range(len(run.times)):
                    yield run.topic, int(run.times[j]), run.raw(j)
            return
        conns = [c for c in self.reader.connections if c.topic in topics]
        if not conns:
            return
        files = self.mcap_files()
        it = self._mcap_messages(files, topics) if files else self._rosbags_messages(conns)
        yield from self._guarded(it, lambda item: (1, item[1]))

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
        if not ros2:
            reader.readers = [LeanRos1Reader(real)]  # opened by AnyReader.open()
        reader.open()
    except BagError:
        raise
    except Exception as exc:
        raise BagCorrupt(f"{real}: cannot open as a {bag_format(real)} recording "
                       f"(damaged, truncated or not a bag): {type(exc).__name__}: {exc}") from exc
    try:
        yield Bag(real, reader)
    finally:
        with contextlib.suppress(Exception):
            reader.close()


# ---------------------------------------------------------------------------------------------
# ROS 1: the index as arrays, chunks scanned by a compiled loop

# chunks are read in place from a memory map; the pages more than this far behind the chunk
# being read are unmapped (the messages a decode batch or the duplicate check still holds
# lie within it, or are faulted in again)
RELEASE_LAG = 32 << 20

_INDEX_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])


def _header_fields(header: bytes) -> dict[bytes, bytes]:
    """A ROS 1 record header: ``u32 length, name=value`` fields."""
    fields, pos = {}, 0
    while pos + 4 <= len(header):
        (n,) = struct.unpack_from("<I", header, pos)
        name, _, value = header[pos + 4:pos + 4 + n].partition(b"=")
        fields[name] = value
        pos += 4 + n
    return fields


class _LazyIndexes(dict):
    """rosbags' per-connection IndexData lists, built only for a connection rosbags' own
    iterator reads (that iterator serves none of ingest's ROS 1 reads)."""

    def __init__(self, arrays: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
        super().__init__()
        self.arrays = arrays

    def __missing__(self, cid: int) -> list:
        times, chunks, offsets = self.arrays[cid]
        entries = [IndexData(int(t), int(c), int(o))
                   for t, c, o in zip(times, chunks, offsets, strict=True)]
        self[cid] = entries
        return entries


class LeanRos1Reader(Reader1):
    """rosbags' ROS 1 reader, its message index read into numpy arrays.

    ``index_arrays[conn id]`` = (record time ns int64, chunk position int64, offset in the
    chunk uint32), sorted by time (stable, as rosbags sorts its index). rosbags' reader
    builds and sorts a Python object per message at open: a third of the read cost of a bag
    of 100 µs event packets.
    """

    def open(self) -> None:
        self._index_parts: dict[int, list[tuple[int, np.ndarray]]] = defaultdict(list)
        super().open()
        arrays = {}
        for c in self.connections:
            parts = self._index_parts.get(c.id, [])
            if parts:
                e = np.concatenate([a for _, a in parts])
                times = e["sec"].astype(np.int64) * 1_000_000_000 + e["nsec"]
                chunks = np.repeat(np.array([p for p, _ in parts], dtype=np.int64),
                                   [len(a) for _, a in parts])
                offsets = np.ascontiguousarray(e["offset"])
                order = np.argsort(times, kind="stable")
                if (np.diff(order) != 1).any():
                    times, chunks, offsets = times[order], chunks[order], offsets[order]
            else:
                times, chunks = np.zeros(0, np.int64), np.zeros(0, np.int64)
                offsets = np.zeros(0, np.uint32)
            arrays[c.id] = (times, chunks, offsets)
            # the chunk infos count each connection's messages too: a check of the index
            listed = sum(i.connection_counts.get(c.id, 0) for i in self.chunk_infos)
            if listed != len(times):
                raise ReaderError1(f"the index lists {len(times)} messages of connection "
                                   f"{c.id}, the chunk infos {listed}")
        del self._index_parts
        # uncompressed chunks are read in place, no copy (and madvise reads ahead)
        self.map: mmap.mmap | None = None
        with contextlib.suppress(OSError, ValueError):  # a file that cannot be mapped: read()
            self.map = mmap.mmap(self.bio.fileno(), 0, access=mmap.ACCESS_READ)  # type: ignore[union-attr]
        with contextlib.suppress(AttributeError, OSError):
            self.map.madvise(mmap.MADV_SEQUENTIAL)  # type: ignore[union-attr]
        self.released = 0
        self.index_arrays = arrays
        self.indexes = _LazyIndexes(arrays)
        self.connections = [type(x)(*x[0:5], len(arrays[x.id][0]), *x[6:])
                            for x in self.connections]

    def release_before(self, pos: int) -> None:
        """Unmap the bag's pages before byte ``pos`` (they stay valid: a later read faults
        them in again from the page cache), so resident memory does not grow with the bag."""
        end = pos - pos % mmap.PAGESIZE
        if end - self.released < RELEASE_LAG // 2:
            return
        with contextlib.suppress(AttributeError, OSError, ValueError):
            self.map.madvise(mmap.MADV_DONTNEED, 0, end)
        self.released = end

    def close(self) -> None:
        super().close()
        with contextlib.suppress(AttributeError, BufferError):  # views left: closed when freed
            self.map.close()

    def read_index_data(self, pos: int, indexes: dict) -> None:
        assert self.bio
        head = self.bio.read(4)
        (hlen,) = struct.unpack("<I", head) if len(head) == 4 else (None,)
        header = self.bio.read(hlen or 0)
        size_raw = self.bio.read(4)
        if hlen is None or len(header) != hlen or len(size_raw) != 4:
            raise ReaderError1(f"index data record at byte {pos} is cut short")
        fields = _header_fields(header)
        try:
            ver, conn, count = (struct.unpack("<I", fields[k])[0]
                                for k in (b"ver", b"conn", b"count"))
        except (KeyError, struct.error):
            raise ReaderError1(f"index data record after the chunk at byte {pos} is "
                               "damaged") from None
        if ver != 1:
            raise ReaderError1(f"IDXDATA version {ver} is not supported.")
        (size,) = struct.unpack("<I", size_raw)
        data = self.bio.read(size)
        if size != 12 * count or len(data) != size:
            raise ReaderError1(f"index data of the chunk at byte {pos} is damaged")
        self._index_parts[conn].append((pos, np.frombuffer(data, dtype=_INDEX_ENTRY)))


@numba.njit(cache=True, nogil=True)
def _locate_records(data, offsets, starts, ends):  # pragma: no cover
    """Message records at ``offsets`` of a chunk: each one's data span; stops at the first
    one that is not a message record or runs past the chunk: (its index, why) or (-1, 0)."""
    size = data.shape[0]
    for k in range(offsets.shape[0]):
        off = np.int64(offsets[k])
        if off + 4 > size:
            return k, 1
        hlen = (np.int64(data[off]) | (np.int64(data[off + 1]) << 8)
                | (np.int64(data[off + 2]) << 16) | (np.int64(data[off + 3]) << 24))
        head_end = off + 4 + hlen
        if head_end + 4 > size:
            return k, 1
        found = False
        for q in range(off + 4, head_end - 3):  # the header holds op=0x02
            if (data[q] == 111 and data[q + 1] == 112 and data[q + 2] == 61
                    and data[q + 3] == 2):
                found = True
                break
        if not found:
            return k, 2
        dlen = (np.int64(data[head_end]) | (np.int64(data[head_end + 1]) << 8)
                | (np.int64(data[head_end + 2]) << 16) | (np.int64(data[head_end + 3]) << 24))
        start = head_end + 4
        if start + dlen > size:
            return k, 1
        starts[k] = start
        ends[k] = start + dlen
    return -1, 0


def _read_chunk(r1: LeanRos1Reader, chunk_pos: int) -> bytes | memoryview:
    info = r1.chunks[chunk_pos]
    if r1.map is None:
        r1.bio.seek(info.datapos)  # type: ignore[union-attr]
        raw: bytes | memoryview = r1.bio.read(info.datasize)  # type: ignore[union-attr]
    else:
        raw = memoryview(r1.map)[info.datapos:info.datapos + info.datasize]
    if len(raw) != info.datasize:
        raise OSError(f"chunk at byte {info.datapos} is cut short")
    if info.decompressor is decompressors["none"]:
        return raw
    return bytes(info.decompressor(bytes(raw)))


def _ros1_runs(r1: LeanRos1Reader, conns: list) -> Iterator[MessageRun]:
    """Runs of ``conns``' messages in record-time order (ties: in ``conns`` order, as a merge
    of the per-connection indexes gives them)."""
    parts = [r1.index_arrays[c.id] for c in conns]
    times = np.concatenate([p[0] for p in parts])
    chunks = np.concatenate([p[1] for p in parts])
    offsets = np.concatenate([p[2] for p in parts])
    which = np.repeat(np.arange(len(conns)), [len(p[0]) for p in parts])
    if len(conns) > 1:
        order = np.argsort(times, kind="stable")
        times, chunks, offsets, which = times[order], chunks[order], offsets[order], which[order]
    # a new run wherever the chunk or the topic changes
    cuts = np.flatnonzero((chunks[1:] != chunks[:-1]) | (which[1:] != which[:-1])) + 1
    bounds = [0, *cuts.tolist(), len(times)]
    chunk_pos, data, buf = None, b"", np.zeros(0, np.uint8)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if a == b:
            continue
        if chunks[a] != chunk_pos:
            chunk_pos = int(chunks[a])
            data = _read_chunk(r1, chunk_pos)
            r1.release_before(r1.chunks[chunk_pos].datapos - RELEASE_LAG)
            buf = np.frombuffer(data, dtype=np.uint8)
        starts = np.empty(b - a, np.int64)
        ends = np.empty(b - a, np.int64)
        bad, why = _locate_records(buf, offsets[a:b], starts, ends)
        good = b - a if bad < 0 else int(bad)
        if good:
            yield MessageRun(conns[which[a]].topic, times[a:a + good], data, starts[:good],
                             ends[:good])
        if bad >= 0:
            off = int(offsets[a + bad])
            if why == 2:
                raise OSError(f"no message record at chunk byte {off} (chunk at {chunk_pos})")
            raise OSError(f"message record at chunk byte {off} runs past its chunk "
                          f"(chunk at {chunk_pos})")
