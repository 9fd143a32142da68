"""The ingest rule's one call: a recording's options from the config, then ingest and its figure."""

from __future__ import annotations

from pathlib import Path

from mmid.ingest.pipeline import run_ingest
from mmid.ingest.qa import plot_event_rate
from mmid.ingest.streams import merge_topics

# Streams every recording must have, whatever the config adds: the reference camera's depth,
# colour and IMU.
ALWAYS_REQUIRED = ("d435i_color", "d435i_depth", "d435i_imu")


def recording_options(section: dict, rec: str, cameras: list[str]) -> dict:
    """The ``ingest`` config section as one recording's options: its own topic overrides
    merged in, and the release's cameras required."""
    options = dict(section)
    overrides = dict(options.pop("recording_topics", {}).get(rec, {}))
    options["topics"] = merge_topics(options["topics"], overrides)
    options["required_streams"] = sorted(set(section["required_streams"]) | set(cameras)
                                         | set(ALWAYS_REQUIRED))
    return options


def run_ingest_rule(bag: Path | list[Path], out_dir: Path, figure: Path, options: dict,
                    rig: Path | None = None) -> dict:
    """Ingest ``bag`` (a recording, or the list of its split files) into ``out_dir``, its
    camera_info checked against ``rig``, and draw its event-rate figure; returns the report."""
    src = [Path(p) for p in bag] if isinstance(bag, list | tuple) else Path(bag)
    report = run_ingest(src, Path(out_dir), options, Path(rig) if rig else None)
    plot_event_rate(Path(out_dir), Path(figure))
    return report
