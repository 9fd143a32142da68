"""rosbag2 recordings read-only: ``metadata.yaml`` (versions 1-9) and its storage files.

``read_metadata`` reads what rosbag2 wrote, tolerating what older or interrupted recorders
leave: an empty or missing ``storage_identifier`` is inferred from the files' magic, a
missing ``metadata.yaml`` from the storage files in the directory (split files ordered by
their index); each inference is a note for the ingest report. Storage files are sources
(``mmid.ingest.sources``): ``SqliteSource`` (the ``messages`` and ``topics`` tables, and
``message_definitions`` where the schema has it; opened immutable, so nothing is written
beside the file) and ``McapSource`` (the ``mcap`` package: chunked with zstd or lz4 or not,
indexed or read linearly where the summary or the footer is missing). Per-message zstd
(``compression_mode: message``) is undone as messages are read; a ``file``-compressed
recording is decompressed into a temporary directory that ``close`` removes.
"""

from __future__ import annotations

import contextlib
import re
import shutil
import sqlite3
import tempfile
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path, PurePath

import yaml

from mmid.errors import BagCorrupt, BagIncomplete, BagUnsupported
from mmid.ingest.sources import Connection, storage_of

STORAGES = {".db3": "sqlite3", ".mcap": "mcap"}
METADATA = "metadata.yaml"
MAX_VERSION = 9
_SPLIT_INDEX = re.compile(r"_(\d+)$")


@dataclass
class Rosbag2Metadata:
    """What a recording's ``metadata.yaml`` says, or what was inferred in its place."""

    directory: Path
    version: int | None
    storage: str  # 'sqlite3' or 'mcap'
    files: list[Path]
    compression_mode: str | None = None  # None, 'file' or 'message'
    compression_format: str | None = None
    topics: dict[str, dict] = field(default_factory=dict)  # name -> type, serialization, count
    notes: list[dict] = field(default_factory=list)


def split_key(path: Path) -> tuple:
    """Order of split files: by the index rosbag2 and ``rosbag record --split`` append
    (``name_0``, ``name_1``, ... ``name_10``), then by name."""
    stem = path.name
    for suffix in (".zstd", ".active", ".bag", ".db3", ".mcap"):
        stem = stem.removesuffix(suffix)
    m = _SPLIT_INDEX.search(stem)
    return (_SPLIT_INDEX.sub("", stem), int(m.group(1)) if m else -1, path.name)


def storage_files(directory: Path) -> list[Path]:
    """The storage files of a rosbag2 directory without metadata, in split order."""
    found = [p for p in directory.iterdir() if p.is_file() and (
        p.suffix in STORAGES or (p.suffix == ".zstd" and Path(p.stem).suffix in STORAGES))]
    return sorted(found, key=split_key)


def _infer_storage(files: list[Path], where: str) -> str:
    kinds = set()
    for f in files:
        kind = storage_of(f)
        if kind is None and f.suffix == ".zstd":
            kind = STORAGES.get(Path(f.stem).suffix)
        if kind not in ("sqlite3", "mcap"):
            raise BagUnsupported(f"{f}: neither an sqlite3 nor an mcap file ({where})")
        kinds.add(kind)
    if len(kinds) != 1:
        raise BagUnsupported(f"{where}: storage files of several kinds ({', '.join(sorted(kinds))})")
    return kinds.pop()


def read_metadata(directory: Path) -> Rosbag2Metadata:
    """The recording's metadata (``metadata.yaml``, or inferred from the files)."""
    directory = Path(directory)
    path = directory / METADATA
    if not path.is_file():
        files = storage_files(directory)
        if not files:
            raise BagIncomplete(f"{directory}: no {METADATA} and no .db3 or .mcap file")
        storage = _infer_storage(files, str(directory))
        comp = "file" if files[0].suffix == ".zstd" else None
        meta = Rosbag2Metadata(directory, None, storage, files, comp, "zstd" if comp else None)
        meta.notes.append({"kind": "metadata_inferred", "file": str(path),
                           "meaning": f"no {METADATA} (a recording that was not closed): "
                                      f"read {len(files)} {storage} file(s) in split order, "
                                      "topics and counts from the files"})
        return meta
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        doc = yaml.load(path.read_text(), Loader=loader)
        info = doc["rosbag2_bagfile_information"]
        version = int(info.get("version", 1))
        listed = info.get("relative_file_paths") or []
        topics = info.get("topics_with_message_count") or []
        if not isinstance(listed, list) or not isinstance(topics, list):
            raise TypeError("relative_file_paths and topics_with_message_count must be lists")
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise BagCorrupt(f"{path}: not a rosbag2 metadata file: {type(exc).__name__}: "
                         f"{exc}") from None
    if version > MAX_VERSION:
        raise BagUnsupported(f"{path}: rosbag2 metadata version {version} (read: 1 to "
                             f"{MAX_VERSION})")
    # versions 1-3 list the files with the bag directory in front, later ones without it
    files = [directory / PurePath(str(x)).name for x in listed]
    missing = [str(f) for f in files if not f.exists()]
    if missing:
        raise BagIncomplete(f"{path}: lists storage files that are not there: {missing}")
    notes: list[dict] = []
    if not files:
        files = storage_files(directory)
        if not files:
            raise BagIncomplete(f"{path}: lists no storage file and the directory holds none")
        notes.append({"kind": "files_inferred", "file": str(path),
                      "meaning": f"relative_file_paths is empty: read the {len(files)} storage "
                                 "file(s) of the directory in split order"})
    mode = str(info.get("compression_mode") or "").lower() or None
    mode = None if mode == "none" else mode
    fmt = str(info.get("compression_format") or "") or None
    if mode not in (None, "file", "message"):
        raise BagUnsupported(f"{path}: compression_mode {mode!r} (read: none, file, message)")
    if mode and fmt != "zstd":
        raise BagUnsupported(f"{path}: compression_format {fmt!r} (read: zstd)")
    declared = str(info.get("storage_identifier") or "")
    actual = _infer_storage(files, str(path))
    if declared != actual:
        notes.append({"kind": "storage_inferred", "file": str(path), "declared": declared,
                      "storage": actual,
                      "meaning": f"storage_identifier {declared!r} "
                                 f"{'is empty' if not declared else 'does not match the files'}"
                                 f": read as {actual}, as the files' first bytes say"})
    meta = Rosbag2Metadata(directory, version, actual, files, mode, fmt, notes=notes)
    for t in topics:
        try:
            tm = t["topic_metadata"]
            meta.topics[str(tm["name"])] = {"type": str(tm["type"]),
                                            "serialization": str(tm.get("serialization_format",
                                                                        "cdr")),
                                            "count": int(t.get("message_count", 0))}
        except (KeyError, TypeError, ValueError) as exc:
            raise BagCorrupt(f"{path}: topics_with_message_count entry {t!r}: {exc}") from None
    return meta


def _zstd_decompress(data: bytes | memoryview) -> bytes:
    import zstandard

    return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=1 << 31)


class SqliteSource:
    """One rosbag2 sqlite3 file (any schema version), opened immutable and read-only."""

    def __init__(self, path: Path, message_zstd: bool = False) -> None:
        self.path = Path(path)
        self.notes: list[dict] = []
        self.message_zstd = message_zstd
        uri = f"{self.path.resolve().as_uri()}?mode=ro&immutable=1"
        try:
            self.db = sqlite3.connect(uri, uri=True, check_same_thread=False)
            tables = {r[0] for r in self.db.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
            if not {"messages", "topics"} <= tables:
                raise sqlite3.DatabaseError("no messages and topics tables")
            definitions: dict[str, tuple[str, str]] = {}
            if "message_definitions" in tables:
                for name, enc, text in self.db.execute(
                        "SELECT topic_type, encoding, encoded_message_definition "
                        "FROM message_definitions ORDER BY id"):
                    definitions.setdefault(str(name), (str(enc or ""), str(text or "")))
            cols = {r[1] for r in self.db.execute("PRAGMA table_info(topics)")}
            ser = "serialization_format" if "serialization_format" in cols else "'cdr'"
            stats = {tid: (n, t0, t1) for tid, n, t0, t1 in self.db.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages "
                "GROUP BY topic_id")}
            self.connections = []
            for tid, name, typ, fmt in self.db.execute(
                    f"SELECT id, name, type, {ser} FROM topics ORDER BY id"):  # noqa: S608
                enc, text = definitions.get(str(typ), ("", ""))
                if enc not in ("ros2msg", "ros2idl"):  # rosbag2 writes 'unknown' for none
                    enc, text = "", ""
                self.connections.append(Connection(int(tid), str(name), str(typ),
                                                   stats.get(tid, (0,))[0], enc, text,
                                                   str(fmt)))
            spans = [(t0, t1) for n, t0, t1 in stats.values() if n]
        except sqlite3.Error as exc:
            with contextlib.suppress(Exception):
                self.db.close()
            raise BagCorrupt(f"{self.path}: cannot open as a rosbag2 sqlite3 file (damaged, "
                             f"truncated or not a bag): {type(exc).__name__}: {exc}") from None
        self._start = min(s[0] for s in spans) if spans else None
        self._end = max(s[1] for s in spans) if spans else None

    @property
    def start_ns(self) -> int | None:
        return self._start

    @property
    def end_ns(self) -> int | None:
        return self._end

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        ids = {c.id: c.topic for c in self.connections if c.topic in topics}
        if not ids:
            return
        marks = ",".join("?" * len(ids))
        # the timestamp index orders ties by rowid (= id): the order rosbag2 wrote them
        cur = self.db.execute(f"SELECT topic_id, timestamp, data FROM messages "  # noqa: S608
                              f"WHERE topic_id IN ({marks}) ORDER BY timestamp, id",
                              tuple(ids))
        unzip = _zstd_decompress if self.message_zstd else None
        for tid, t, data in cur:
            yield ids[tid], int(t), (unzip(data) if unzip else data)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.db.close()


class McapSource:
    """One mcap file: indexed through its summary, else read linearly (file order)."""

    def __init__(self, path: Path, message_zstd: bool = False) -> None:
        from mcap.reader import SeekingReader

        self.path = Path(path)
        self.notes: list[dict] = []
        self.message_zstd = message_zstd
        self.f = open(self.path, "rb")  # noqa: SIM115 - closed by close()
        self.summary = None
        try:
            with contextlib.suppress(Exception):  # no footer or summary: scanned below
                self.summary = SeekingReader(self.f).get_summary()
            indexed = bool(self.summary is not None and self.summary.statistics is not None
                           and self.summary.chunk_indexes)
            if indexed:
                s = self.summary
                schemas, channels = s.schemas, s.channels
                counts = dict(s.statistics.channel_message_counts)
                n = s.statistics.message_count
                self._start = s.statistics.message_start_time if n else None
                self._end = s.statistics.message_end_time if n else None
                self.linear = False
            else:
                schemas, channels, counts = self._scan()
                self.linear = True
        except BagCorrupt:
            self.f.close()
            raise
        except Exception as exc:
            self.f.close()
            raise BagCorrupt(f"{self.path}: cannot open as an mcap file (damaged, truncated or "
                             f"not a bag): {type(exc).__name__}: {exc}") from None
        self.connections = []
        for cid, ch in sorted(channels.items()):
            sc = schemas.get(ch.schema_id)
            enc = sc.encoding if sc is not None and sc.encoding in ("ros2msg", "ros2idl") else ""
            text = sc.data.decode(errors="replace") if enc else ""
            name = sc.name if sc is not None else ""
            self.connections.append(Connection(cid, ch.topic, name, int(counts.get(cid, 0)),
                                               enc, text, ch.message_encoding))

    def _scan(self) -> tuple[dict, dict, dict]:
        """Schemas, channels and message counts by reading every record (no summary)."""
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas: dict = {}
        channels: dict = {}
        counts: dict[int, int] = defaultdict(int)
        t0 = t1 = None
        self.f.seek(0)
        stopped = None
        n = 0
        try:
            for rec in StreamReader(self.f, record_size_limit=1 << 31).records:
                if isinstance(rec, Message):
                    counts[rec.channel_id] += 1
                    n += 1
                    t0 = rec.log_time if t0 is None else min(t0, rec.log_time)
                    t1 = rec.log_time if t1 is None else max(t1, rec.log_time)
                elif isinstance(rec, Channel):
                    channels.setdefault(rec.id, rec)
                elif isinstance(rec, Schema):
                    schemas.setdefault(rec.id, rec)
        except Exception as exc:  # a file cut short ends in the middle of a record
            stopped = f"{type(exc).__name__} after {n} messages"
        self.readable = n
        self._start, self._end = t0, t1
        note = {"kind": "mcap_read_linearly", "file": str(self.path), "messages": n,
                "meaning": "no summary or index (a recording that was not closed, or written "
                           "without one): read record by record in file order"}
        if stopped:
            note["stopped"] = stopped
        self.notes.append(note)
        return schemas, channels, dict(counts)

    @property
    def start_ns(self) -> int | None:
        return self._start

    @property
    def end_ns(self) -> int | None:
        return self._end

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        wanted = {c.id: c.topic for c in self.connections if c.topic in topics}
        if not wanted:
            return
        unzip = _zstd_decompress if self.message_zstd else None
        if not self.linear:
            from mcap.reader import SeekingReader

            self.f.seek(0)
            reader = SeekingReader(self.f)
            for _, channel, msg in reader.iter_messages(topics=sorted(set(wanted.values())),
                                                        log_time_order=True):
                yield channel.topic, msg.log_time, (unzip(msg.data) if unzip else msg.data)
            return
        from mcap.records import Message
        from mcap.stream_reader import StreamReader

        self.f.seek(0)
        records = StreamReader(self.f, record_size_limit=1 << 31).records
        seen = 0
        while seen < self.readable:  # what the scan found readable, no further
            rec = next(records)
            if isinstance(rec, Message):
                seen += 1
                topic = wanted.get(rec.channel_id)
                if topic is not None:
                    yield topic, rec.log_time, (unzip(rec.data) if unzip else rec.data)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.f.close()


class Unzipped:
    """A file-compressed recording's storage files, decompressed into a temporary directory
    (removed by ``close``); the recording itself is only read."""

    def __init__(self, files: list[Path]) -> None:
        import zstandard

        self.dir = Path(tempfile.mkdtemp(prefix="mmid-rosbag2-"))
        self.files = []
        try:
            for f in files:
                out = self.dir / Path(f.name).stem  # x.db3.zstd -> x.db3
                with open(f, "rb") as src, open(out, "wb") as dst:
                    zstandard.ZstdDecompressor().copy_stream(src, dst)
                self.files.append(out)
        except Exception as exc:
            self.close()
            raise BagCorrupt(f"{f}: cannot decompress the zstd storage file: "
                             f"{type(exc).__name__}: {exc}") from None

    def close(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


def open_storage(path: Path, storage: str, message_zstd: bool = False
                 ) -> SqliteSource | McapSource:
    if storage == "sqlite3":
        return SqliteSource(path, message_zstd)
    return McapSource(path, message_zstd)
