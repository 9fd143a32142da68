"""Containers as real recorders write them: the storage variants of a synthetic recording.

``write_container(path, items, connections, container)`` stores serialized messages
``(record time ns, key, raw)`` the way ``container`` says a recorder stored them:

- ROS 1 (``rosbag record``): chunks uncompressed, bz2 or lz4; no index (``index_pos`` 0 and
  no index section: a recording that was never closed); split into ``NAME_0.bag``,
  ``NAME_1.bag``, ... of ``split_ns`` of record time each (``rosbag record --split``).
- rosbag2 (``ros2 bag record``), sqlite3 or mcap: schemas ``ros2msg`` or ``ros2idl`` (IDL
  text with its ``#include``s, as rosbag2 records a type it knows by its .idl only) or none;
  mcap chunks zstd, lz4 or uncompressed, unchunked, without summary and index; split files
  ``NAME_0.mcap``, ...; ``metadata.yaml`` of any version 1-9, with an empty
  ``storage_identifier`` (older rosbag2), or missing (a recorder that was killed).

The default container writes exactly what rosbags' writers write (the demo rows' bytes).
"""

from __future__ import annotations

import itertools
import os
import shutil
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import yaml
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from mmid.errors import ConfigError
from mmid.formats.rosmsgs import ros2idl_definition, typestore

FORMATS = ("ros1", "mcap", "db3")
ROS1_CHUNKS = ("default", "none", "bz2", "lz4")
MCAP_CHUNKS = ("default", "none", "zstd", "lz4")
SCHEMAS = ("ros2msg", "ros2idl", "none")
METADATA = ("full", "empty_storage_id", "missing")


@dataclass(frozen=True)
class Container:
    """How a recorder stored a recording (the defaults: what rosbags' writers write)."""

    format: str = "ros1"  # ros1, mcap or db3
    chunks: str = "default"  # ros1: none, bz2, lz4; mcap: none, zstd, lz4
    chunked: bool = True  # mcap: messages inside chunks
    indexed: bool = True  # ros1: the index section; mcap: the summary and its indexes
    schemas: str = "ros2msg"  # rosbag2: ros2msg, ros2idl, none
    metadata: str = "full"  # rosbag2: full, empty_storage_id, missing
    metadata_version: int = 8  # rosbag2 metadata.yaml version, 1-9
    split_ns: int = 0  # record time a file spans (0: one file)

    @property
    def is_default(self) -> bool:
        return replace(self, format="ros1") == Container()

    def check(self, where: str) -> None:
        bad = []
        if self.format not in FORMATS:
            bad.append(f"format {self.format!r} not in {list(FORMATS)}")
        chunks = ROS1_CHUNKS if self.format == "ros1" else MCAP_CHUNKS
        if self.chunks not in chunks or (self.format == "db3" and self.chunks != "default"):
            bad.append(f"chunks {self.chunks!r} does not apply to {self.format}")
        if self.schemas not in SCHEMAS or (self.format == "ros1" and self.schemas != "ros2msg"):
            bad.append(f"schemas {self.schemas!r} does not apply to {self.format}")
        if self.metadata not in METADATA or not 1 <= self.metadata_version <= 9:
            bad.append(f"metadata {self.metadata!r} version {self.metadata_version}")
        if self.format != "mcap" and not self.chunked:
            bad.append("only mcap can be unchunked")
        if self.format == "db3" and not self.indexed:
            bad.append("an sqlite3 file has no index to leave out")
        if self.split_ns < 0:
            bad.append("split_ns must be >= 0")
        if bad:
            raise ConfigError(f"{where}: container: {'; '.join(bad)}")


def write_container(path: Path, items: Iterable[tuple[int, str, bytes]],
                    connections: dict[str, tuple[str, str]], container: Container,
                    name: str = "bag", serialization: dict[str, str] | None = None,
                    definitions: dict[str, tuple[str, str]] | None = None) -> list[Path]:
    """Write ``items`` (record time ns, key, raw) into ``path``: a ROS 1 file (or, split, a
    directory of NAME_k.bag files) or a rosbag2 directory. ``connections`` is key -> (topic,
    type); ``serialization`` key -> a serialization other than CDR, ``definitions`` key ->
    (format, text) a definition to record instead of the type's own. Returns the files."""
    container.check(str(path))
    if container.format == "ros1":
        return _write_ros1(path, items, connections, container, name)
    return _write_rosbag2(Path(path), items, connections, container, serialization or {},
                          definitions or {})


# ---------------------------------------------------------------------------------------------
# ROS 1

class _Counted:
    """Items passed through, counted per key, with their first and last record time."""

    def __init__(self, items: Iterable, keys: dict[str, int]) -> None:
        self.items, self.keys = items, keys
        self.n, self.t0, self.t1 = 0, None, None

    def __iter__(self):
        for it in self.items:
            self.keys[it[1]] = self.keys.get(it[1], 0) + 1
            self.n += 1
            self.t0 = it[0] if self.t0 is None else self.t0
            self.t1 = it[0]
            yield it


def _parts(items: Iterable, split_ns: int) -> Iterator[Iterable]:
    """Split record-time-ordered items into files of ``split_ns`` each (by the first's time).

    Lazily: a file's items are consumed before the next file's begin, as a recorder writes."""
    stream = iter(items)
    first = next(stream, None)
    if first is None:
        yield []
        return
    t0 = first[0]
    for _, part in itertools.groupby(itertools.chain([first], stream),
                                     key=lambda it: (it[0] - t0) // split_ns):
        yield part


class Ros1Writer(Writer1):
    """rosbags' ROS 1 writer without the index of the chunks it has written: it keeps every
    message's (time, offset) to the end, though closing needs only their count per
    connection, so its memory grew with the recording. The same bytes."""

    def write_chunk(self, chunk: object) -> None:
        super().write_chunk(chunk)
        if chunk.pos != -1:  # written: close() reads len() of each list alone
            chunk.connections = {cid: range(len(items))
                                 for cid, items in chunk.connections.items()}


def _write_ros1(path: Path, items: Iterable, connections: dict, container: Container,
                name: str) -> list[Path]:
    if container.split_ns:
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        out = []
        for k, part in enumerate(_parts(items, container.split_ns)):
            f = path / f"{name}_{k}.bag"
            _write_ros1_file(f, part, connections, container, lazy=True)
            out.append(f)
        return out
    _write_ros1_file(Path(path), items, connections, container, lazy=False)
    return [Path(path)]


def _write_ros1_file(path: Path, items: Iterable, connections: dict, container: Container,
                     lazy: bool) -> None:
    store = typestore(False)
    writer = Ros1Writer(path)
    if container.chunks not in ("default", "none"):
        writer.set_compression(Writer1.CompressionFormat[container.chunks.upper()])
    with writer:
        conns = {}
        if not lazy:  # rosbags' writer: every connection up front (the demo rows' bytes)
            for key, (topic, msgtype) in connections.items():
                conns[key] = writer.add_connection(topic, msgtype, typestore=store)
        for t, key, raw in items:
            if key not in conns:  # rosbag record: a connection when its first message comes
                topic, msgtype = connections[key]
                conns[key] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[key], t, raw)
    if not container.indexed:
        drop_ros1_index(path)


def drop_ros1_index(path: Path) -> None:
    """Make ``path`` what ``rosbag record`` leaves when it is killed: the bag header's
    ``index_pos`` 0 and no index section after the last chunk (its index data records stay)."""
    with open(path, "r+b") as f:
        f.readline()
        start = f.tell()
        (hlen,) = struct.unpack("<I", f.read(4))
        header = bytearray(f.read(hlen))
        pos = 0
        index_pos = None
        while pos + 4 <= hlen:
            (n,) = struct.unpack_from("<I", header, pos)
            if header[pos + 4:pos + 14] == b"index_pos=":
                (index_pos,) = struct.unpack_from("<Q", header, pos + 14)
                struct.pack_into("<Q", header, pos + 14, 0)
            pos += 4 + n
        if index_pos is None:
            raise ValueError(f"{path}: no index_pos in the bag header")
        f.seek(start + 4)
        f.write(bytes(header))
        f.truncate(index_pos)


# ---------------------------------------------------------------------------------------------
# rosbag2

def _write_rosbag2(path: Path, items: Iterable, connections: dict, container: Container,
                   serialization: dict, definitions: dict) -> list[Path]:
    """A rosbag2 directory ``path`` (which must not exist yet)."""
    plain = (container.chunks == "default" and container.chunked and container.indexed)
    ext = ".mcap" if container.format == "mcap" else ".db3"
    keys: dict[str, int] = {}
    if plain and not container.split_ns:
        counted = _Counted(items, keys)
        _write_rosbag2_rosbags(path, counted, connections, container, serialization,
                               definitions)
        files = [path / f"{path.name}{ext}"]
        if container.metadata == "missing":
            (path / "metadata.yaml").unlink()
        elif container.metadata != "full" or container.metadata_version not in (8, 9):
            _write_metadata(path, files, [counted], keys, connections, container,
                            serialization)
        return files
    parts = _parts(items, container.split_ns) if container.split_ns else [items]
    path.mkdir(parents=True)
    stages = path.parent / f".{path.name}.parts"
    files, counted_parts = [], []
    try:
        for k, items_k in enumerate(parts):
            part = _Counted(items_k, keys)
            counted_parts.append(part)
            stem = f"{path.name}_{k}" if container.split_ns else path.name
            target = path / f"{stem}{ext}"
            if plain:
                _write_rosbag2_rosbags(stages / stem, part, connections, container,
                                       serialization, definitions)
                os.replace(stages / stem / f"{stem}{ext}", target)
            else:
                _write_mcap(target, part, connections, container, serialization, definitions)
            files.append(target)
    finally:
        shutil.rmtree(stages, ignore_errors=True)
    if container.metadata != "missing":
        _write_metadata(path, files, counted_parts, keys, connections, container, serialization)
    return files


def _definition(store: object, msgtype: str, container: Container, override: tuple | None
                ) -> tuple[str | None, str | None]:
    """(msgdef, rihs01) to record, or (None, None) for the type's own ros2msg."""
    if override is not None:
        return override[1], "RIHS01_" + "0" * 64
    if container.schemas == "ros2idl":
        return ros2idl_definition(store, msgtype), store.hash_rihs01(msgtype)  # type: ignore[attr-defined]
    return None, None


def _write_rosbag2_rosbags(stage: Path, items: Iterable, connections: dict,
                           container: Container, serialization: dict,
                           definitions: dict) -> None:
    """rosbags' writer: the directory ``stage``, its storage file named after it."""
    store = typestore(True)
    plugin = StoragePlugin.MCAP if container.format == "mcap" else StoragePlugin.SQLITE3
    version = container.metadata_version if container.metadata_version in (8, 9) else 8
    writer = Writer2(stage, version=version, storage_plugin=plugin)
    with writer:
        conns = {}
        for key, (topic, msgtype) in connections.items():
            msgdef, rihs = _definition(store, msgtype, container, definitions.get(key))
            kwargs = {"serialization_format": serialization[key]} if key in serialization else {}
            if msgdef is not None:
                conns[key] = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs,
                                                   **kwargs)
            else:
                conns[key] = writer.add_connection(topic, msgtype, typestore=store, **kwargs)
        for t, key, raw in items:
            writer.write(conns[key], t, raw)


def _write_mcap(path: Path, items: Iterable, connections: dict, container: Container,
                serialization: dict, definitions: dict) -> None:
    """An mcap file by the mcap package: chunk compression, no chunks or no summary."""
    from mcap.writer import CompressionType, IndexType, Writer

    store = typestore(True)
    comp = {"default": CompressionType.ZSTD, "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[container.chunks]
    indexed = container.indexed
    with open(path, "wb") as f:
        w = Writer(f, compression=comp, use_chunking=container.chunked,
                   index_types=IndexType.ALL if indexed else IndexType.NONE,
                   repeat_channels=indexed, repeat_schemas=indexed, use_statistics=indexed,
                   use_summary_offsets=indexed)
        w.start(profile="ros2", library="mmid.synth")
        ids = {}
        for key, (topic, msgtype) in connections.items():
            override = definitions.get(key)
            if override is not None:
                enc, text = override
            elif container.schemas == "ros2idl":
                enc, text = "ros2idl", ros2idl_definition(store, msgtype)
            elif container.schemas == "ros2msg":
                enc, text = "ros2msg", store.generate_msgdef(msgtype, ros_version=2)[0]
            else:
                enc, text = "", ""
            sid = w.register_schema(msgtype, enc, text.encode())
            ids[key] = w.register_channel(topic, serialization.get(key, "cdr"), sid,
                                          {"offered_qos_profiles": ""})
        seq: dict[str, int] = {}
        for t, key, raw in items:
            seq[key] = seq.get(key, 0) + 1
            w.add_message(ids[key], log_time=t, data=raw, publish_time=t, sequence=seq[key])
        w.finish()


def _write_metadata(path: Path, files: list[Path], parts: list[_Counted], keys: dict,
                    connections: dict, container: Container, serialization: dict) -> None:
    """metadata.yaml of ``container.metadata_version`` for the storage ``files``."""
    v = container.metadata_version
    per_file = [{"path": f.name, "starting_time": {"nanoseconds_since_epoch": p.t0 or 0},
                 "duration": {"nanoseconds": (p.t1 or 0) - (p.t0 or 0)}, "message_count": p.n}
                for f, p in zip(files, parts, strict=True)]
    t0 = min((p.t0 for p in parts if p.n), default=None)
    t1 = max((p.t1 for p in parts if p.n), default=None)
    counts = {connections[k][0]: n for k, n in keys.items()}
    storage = "mcap" if container.format == "mcap" else "sqlite3"
    info: dict = {"version": v,
                  "storage_identifier": "" if container.metadata == "empty_storage_id" else storage,
                  "duration": {"nanoseconds": (t1 or 0) - (t0 or 0)},
                  "starting_time": {"nanoseconds_since_epoch": t0 or 0},
                  "message_count": sum(counts.values()), "topics_with_message_count": []}
    for key, (topic, msgtype) in connections.items():
        tm: dict = {"name": topic, "type": msgtype,
                    "serialization_format": serialization.get(key, "cdr")}
        if v >= 4:
            tm["offered_qos_profiles"] = ""
        if v >= 7:
            tm["type_description_hash"] = ""
        info["topics_with_message_count"].append({"topic_metadata": tm,
                                                  "message_count": counts.get(topic, 0)})
    if v >= 3:
        info["compression_format"] = ""
        info["compression_mode"] = ""
    # versions 1-3 name the files with the bag directory in front
    info["relative_file_paths"] = [f"{path.name}/{f.name}" if v < 4 else f.name for f in files]
    if v >= 5:
        info["files"] = per_file
    if v >= 6:
        info["custom_data"] = None
    if v >= 8:
        info["ros_distro"] = "mmid.synth"
    (path / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info},
                                                       sort_keys=False))
