"""What every container reader hands the recording: its files' connections and messages.

A *source* is one storage file (a ROS 1 ``.bag``, a ``.db3``, a ``.mcap``) opened read-only.
It lists its ``Connection`` records (topic, type, count, the definition it carries, the
serialization) and yields raw messages ``(topic, record time ns, bytes)`` in record-time
order. ``mmid.ingest.bagio`` joins a recording's sources (split files) into one.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

# File magics: the storage of a file whatever its name or its metadata say.
SQLITE_MAGIC = b"SQLite format 3\x00"
MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"


@dataclass(frozen=True)
class Connection:
    """One topic of one storage file."""

    id: int  # the file's own id of the connection, topic or channel
    topic: str
    msgtype: str
    count: int
    definition_format: str  # 'ros1msg', 'ros2msg', 'ros2idl', or '' (none carried)
    definition: str
    serialization: str  # 'ros1', 'cdr' or what the file names


class Source(Protocol):
    path: Path
    connections: list[Connection]
    notes: list[dict]  # what reading it found and did (a repair, an inference)

    @property
    def start_ns(self) -> int | None: ...

    @property
    def end_ns(self) -> int | None: ...

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes | memoryview]]: ...

    def close(self) -> None: ...


def storage_of(path: Path) -> str | None:
    """'ros1', 'sqlite3' or 'mcap' from a file's first bytes; None for anything else."""
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        return None
    if head.startswith(SQLITE_MAGIC):
        return "sqlite3"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    return None
