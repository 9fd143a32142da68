"""Which clock stamps each stream, and its map into the reference clock (the sync result's)."""

from __future__ import annotations

from pathlib import Path

from mmid.errors import ExportInputError, ReleaseIncomplete
from mmid.formats.clock_mapping import ClockMap, load_sync

# Which clock stamps each stream (names from docs/ARCHITECTURE.md).
CLOCK_OF = {"d435i_color": "d435i", "d435i_depth": "d435i", "d435i_imu": "d435i",
            "davis": "davis", "davis_imu": "davis", "evk4": "evk4"}


def load_clocks(sync_json: Path) -> dict[str, ClockMap]:
    """Clock maps per clock name (the sync stage's own ClockMap, so export agrees with it)."""
    return load_sync(sync_json)


def clock_of(clocks: dict[str, ClockMap], stream: str, source: Path) -> ClockMap:
    """The clock map of ``stream`` (``source``: the file the stream came from, for messages)."""
    name = CLOCK_OF.get(stream)
    if name is None:
        raise ExportInputError(f"{source}: unknown stream {stream!r} (no clock assigned)")
    if name not in clocks:
        raise ReleaseIncomplete(f"{source}: stream {stream!r} needs clock {name!r}, "
                                "which the sync result does not map")
    return clocks[name]
