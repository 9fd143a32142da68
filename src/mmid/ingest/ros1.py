"""ROS 1 bags (format 2.0) read chunk by chunk, indexed or not.

rosbags' ROS 1 reader opens an indexed bag; its message index is read into numpy arrays
(rosbags builds a Python object per message), and each decompressed chunk's records are
located and checked by one compiled pass, which hands out *runs*: consecutive messages of
one topic in one chunk, as offsets into the chunk (``MessageRun``), so per-message work can
stay out of Python.

A bag without an index (``index_pos`` 0: a recording that was not closed, or whose index
was never written; ``rosbag reindex`` repairs it on disk) is indexed in memory by walking
its chunks, as ``rosbag reindex`` does, unless the policy refuses it; a cut-off last chunk
gives the whole messages it holds (uncompressed) or is dropped (compressed), and the
repair is a note of the source. The file itself is never written.
"""

from __future__ import annotations

import contextlib
import mmap
import struct
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np
from rosbags.interfaces import (
    Connection as RosbagsConnection,
)
from rosbags.interfaces import (
    ConnectionExtRosbag1,
    MessageDefinition,
    MessageDefinitionFormat,
)
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as ReaderError1
from rosbags.rosbag1.reader import Chunk, ChunkInfo, IndexData, decompressors, normalize
from rosbags.typesys.msg import normalize_msgtype

from mmid.errors import BagCorrupt
from mmid.ingest.sources import Connection

# chunks are read in place from a memory map; the pages more than this far behind the chunk
# being read are unmapped (the messages a decode batch or the duplicate check still holds
# lie within it, or are faulted in again)
RELEASE_LAG = 32 << 20

_INDEX_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])

OP_MSGDATA, OP_BAGHEADER, OP_IDXDATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7
UNINDEXED_POLICIES = ("repair", "error")


class MessageRun(NamedTuple):
    """Consecutive messages of one topic stored in one ROS 1 chunk, in record-time order."""

    topic: str
    times: np.ndarray  # record time, ns (int64)
    data: bytes | memoryview  # the decompressed chunk
    starts: np.ndarray  # message j is data[starts[j]:ends[j]] (int64)
    ends: np.ndarray

    def raw(self, j: int) -> memoryview:
        return memoryview(self.data)[int(self.starts[j]):int(self.ends[j])]


def _header_fields(header: bytes | memoryview) -> dict[bytes, bytes]:
    """A ROS 1 record header: ``u32 length, name=value`` fields."""
    fields, pos = {}, 0
    header = bytes(header)
    while pos + 4 <= len(header):
        (n,) = struct.unpack_from("<I", header, pos)
        name, _, value = header[pos + 4:pos + 4 + n].partition(b"=")
        fields[name] = value
        pos += 4 + n
    return fields


def bag_index_pos(path: Path) -> tuple[int, int, int]:
    """(index_pos, end of the bag header record, file size) of a ROS 1 bag 2.0."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        magic = f.readline()
        if magic != b"#ROSBAG V2.0\n":
            raise ReaderError1(f"file magic {magic[:16]!r} is not a ROS 1 bag 2.0")
        start = f.tell()
        head = f.read(4)
        if len(head) < 4:
            raise ReaderError1("the bag header record is cut short")
        (hlen,) = struct.unpack("<I", head)
        fields = _header_fields(f.read(hlen))
        dlen_raw = f.read(4)
        if len(dlen_raw) < 4 or b"index_pos" not in fields or fields.get(b"op") != bytes([3]):
            raise ReaderError1("the bag header record is damaged")
        (dlen,) = struct.unpack("<I", dlen_raw)
        (index_pos,) = struct.unpack("<Q", fields[b"index_pos"])
    return index_pos, start + 8 + hlen + dlen, size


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
    """rosbags' ROS 1 reader, its message index read into numpy arrays; an unindexed bag
    indexed in memory (``unindexed='repair'``) or refused with the reindex hint.

    ``index_arrays[conn id]`` = (record time ns int64, chunk position int64, offset in the
    chunk uint32), sorted by time (stable, as rosbags sorts its index). rosbags' reader
    builds and sorts a Python object per message at open: a third of the read cost of a bag
    of 100 µs event packets.
    """

    def __init__(self, path: Path, unindexed: str = "repair") -> None:
        super().__init__(path)
        self.unindexed = unindexed
        self.notes: list[dict] = []

    def open(self) -> None:
        self._index_parts: dict[int, list[tuple[int, np.ndarray]]] = defaultdict(list)
        index_pos, header_end, size = bag_index_pos(Path(self.path))
        if index_pos == 0 or index_pos >= size:
            if self.unindexed == "error":
                raise BagCorrupt(f"{self.path}: the bag has no index (index_pos {index_pos}: "
                                 "a recording that was not closed); run `rosbag reindex "
                                 f"{self.path}` on a copy, or set ingest.policies.unindexed: "
                                 "repair to index it in memory")
            self.bio = Path(self.path).open("rb")
            try:
                self._index_in_memory(header_end, size, index_pos)
            except BaseException:
                with contextlib.suppress(Exception):
                    self.bio.close()
                self.bio = None
                raise
        else:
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

    # -- a bag without an index
    def _index_in_memory(self, pos: int, size: int, index_pos: int) -> None:
        """Walk the records after the bag header: chunks (their connection and message
        records make the index), and the connection records of a partial index section."""
        f = self.bio
        assert f is not None
        conns: dict[int, RosbagsConnection] = {}
        self.chunks, self.chunk_infos = {}, []
        messages, stop = 0, None
        orphans = 0
        while pos < size and stop is None:
            rec = _record_at(f, pos, size)
            if rec is None:
                stop = f"a record at byte {pos} is cut short ({size - pos} bytes left)"
                break
            fields, data_pos, data_len = rec
            op = fields.get(b"op", b"\0")[0]
            if op == OP_CHUNK:
                comp = fields.get(b"compression", b"").decode(errors="replace")
                if comp not in decompressors:
                    raise ReaderError1(f"chunk at byte {pos}: compression {comp!r} is not "
                                       "supported")
                f.seek(data_pos)
                raw = f.read(min(data_len, size - data_pos))
                if len(raw) < data_len:
                    if comp != "none":
                        stop = (f"the {comp} chunk at byte {pos} is cut short ({len(raw)} of "
                                f"{data_len} bytes): dropped")
                        break
                    stop = (f"the chunk at byte {pos} is cut short ({len(raw)} of "
                            f"{data_len} bytes): its whole messages kept")
                    data = raw
                else:
                    try:
                        data = decompressors[comp](raw)
                    except Exception as exc:  # bz2 / lz4 raise their own kinds
                        stop = (f"the {comp} chunk at byte {pos} does not decompress "
                                f"({type(exc).__name__}): dropped with what follows")
                        break
                found = _walk_chunk(data, conns, self)
                counts: dict[int, int] = defaultdict(int)
                times = []
                for cid, entries in found.items():
                    if cid not in conns:
                        orphans += len(entries)
                        continue
                    arr = np.array(entries, dtype=_INDEX_ENTRY)
                    self._index_parts[cid].append((pos, arr))
                    counts[cid] += len(arr)
                    times.append(arr["sec"].astype(np.int64) * 1_000_000_000 + arr["nsec"])
                self.chunks[pos] = Chunk(len(raw), data_pos, decompressors[comp])
                if counts:
                    t = np.concatenate(times)
                    self.chunk_infos.append(ChunkInfo(pos, int(t.min()), int(t.max()) + 1,
                                                      dict(counts)))
                    messages += int(len(t))
            elif op == OP_CONNECTION:
                f.seek(data_pos)
                conn = _connection(fields, f.read(data_len), self)
                conns.setdefault(conn.id, conn)
            elif op not in (OP_IDXDATA, OP_CHUNK_INFO):
                stop = f"record at byte {pos} has op {op}, not a chunk or an index record"
                break
            pos = data_pos + data_len
        self.connections = sorted(conns.values(), key=lambda c: c.id)
        note = {"kind": "ros1_indexed_in_memory", "file": str(self.path),
                "chunks": len(self.chunk_infos), "messages": messages,
                "meaning": ("the bag has no index (a recording that was not closed)"
                            if index_pos == 0 else
                            f"the bag's index (at byte {index_pos}) lies past its end (the "
                            f"file is cut short at {size} bytes)")
                           + ": its chunks were walked and indexed in memory "
                             "(policies.unindexed); the file is unchanged"}
        if stop:
            note["stopped"] = stop
        if orphans:
            note["messages_without_connection"] = orphans
        self.notes.append(note)


def _record_at(f, pos: int, size: int) -> tuple[dict[bytes, bytes], int, int] | None:
    """(header fields, data position, data length) of the record at ``pos``; None when the
    record's header or length runs past the file's end."""
    if pos + 4 > size:
        return None
    f.seek(pos)
    (hlen,) = struct.unpack("<I", f.read(4))
    if pos + 8 + hlen > size:
        return None
    fields = _header_fields(f.read(hlen))
    (dlen,) = struct.unpack("<I", f.read(4))
    return fields, pos + 8 + hlen, dlen


def _u32(b: bytes) -> int:
    return struct.unpack("<I", b)[0]


def _connection(fields: dict[bytes, bytes], data: bytes, owner: object) -> RosbagsConnection:
    """A connection record (header: conn, topic; data: the connection header) as rosbags'
    Connection, as rosbags' own reader builds it."""
    info = _header_fields(data)
    typ = info.get(b"type", b"").decode()
    latching = info.get(b"latching", b"").decode()
    return RosbagsConnection(
        _u32(fields[b"conn"]), normalize(fields[b"topic"].decode()), normalize_msgtype(typ),
        MessageDefinition(MessageDefinitionFormat.MSG,
                          info.get(b"message_definition", b"").decode()),
        info.get(b"md5sum", b"").decode(), 0,
        ConnectionExtRosbag1(info[b"callerid"].decode() if b"callerid" in info else None,
                             int(latching) if latching else None),
        owner)


def _walk_chunk(data: bytes | memoryview, conns: dict, owner: object
                ) -> dict[int, list[tuple[int, int, int]]]:
    """The message records of a decompressed chunk: conn id -> (sec, nsec, offset) in
    chunk order; connection records found on the way join ``conns``. Stops at the first
    record that runs past the chunk (a chunk cut short)."""
    out: dict[int, list[tuple[int, int, int]]] = defaultdict(list)
    mv = memoryview(data)
    n, pos = len(mv), 0
    while pos + 4 <= n:
        (hlen,) = struct.unpack_from("<I", mv, pos)
        if pos + 8 + hlen > n:
            break
        fields = _header_fields(mv[pos + 4:pos + 4 + hlen])
        (dlen,) = struct.unpack_from("<I", mv, pos + 4 + hlen)
        start = pos + 8 + hlen
        if start + dlen > n:
            break
        op = fields.get(b"op", b"\0")[0]
        if op == OP_MSGDATA:
            t = fields.get(b"time", b"")
            if len(t) != 8 or b"conn" not in fields:
                break
            sec, nsec = struct.unpack("<II", t)
            out[_u32(fields[b"conn"])].append((sec, nsec, pos))
        elif op == OP_CONNECTION:
            conn = _connection(fields, bytes(mv[start:start + dlen]), owner)
            conns.setdefault(conn.id, conn)
        else:
            break
        pos = start + dlen
    return out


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


def ros1_runs(r1: LeanRos1Reader, conns: list) -> Iterator[MessageRun]:
    """Runs of ``conns``' messages in record-time order (ties: in ``conns`` order, as a merge
    of the per-connection indexes gives them)."""
    if not conns:
        return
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


class Ros1Source:
    """One ROS 1 bag file as a source (``mmid.ingest.sources``), with runs."""

    def __init__(self, path: Path, unindexed: str = "repair") -> None:
        self.path = Path(path)
        self.reader = LeanRos1Reader(self.path, unindexed)
        self.reader.open()
        self.notes = self.reader.notes
        self.connections = [
            Connection(c.id, c.topic, c.msgtype, c.msgcount, "ros1msg", c.msgdef.data, "ros1")
            for c in self.reader.connections]

    @property
    def start_ns(self) -> int | None:
        infos = self.reader.chunk_infos
        return min(i.start_time for i in infos) if infos else None

    @property
    def end_ns(self) -> int | None:
        infos = self.reader.chunk_infos
        return max(i.end_time for i in infos) - 1 if infos else None

    def _conns(self, topics: set[str]) -> list:
        return [c for c in self.reader.connections if c.topic in topics]

    def runs(self, topics: set[str]) -> Iterator[MessageRun]:
        yield from ros1_runs(self.reader, self._conns(topics))

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, memoryview]]:
        for run in self.runs(topics):
            for j in range(len(run.times)):
                yield run.topic, int(run.times[j]), run.raw(j)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.reader.close()
