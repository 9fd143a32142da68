"""The ingest directory (``work/{rec}/ingest/``): what ingest writes and every later stage reads.

One place for its file names, so writer and readers cannot drift apart:

- ``events/{cam}.parquet``: events, columns ``t`` (int64 µs, the camera's own clock), ``x``,
  ``y``, ``p``; ``events/{cam}_trigger.parquet`` the camera's trigger pulses;
  ``events/{cam}.json`` the stream's metadata and ``events/{cam}.index.npy`` its time index;
  ``events/{cam}.packets.parquet``, one row per message that carried events: ``t_last`` (its
  last event, µs in the camera's clock) and ``t_record`` (its record time, µs, host clock),
  where the decoder tells a message's events apart (not for libcaer_cmp).
- ``imu/{device}_imu.parquet``: IMU samples (``t`` in the device's clock, ``t_record``).
- ``frames/{stream}.parquet``: the frames' ``index``, ``t`` (sensor clock) and ``t_record``;
  the frames in ``frames/{stream}.npy``, the stack ``(N, ...)`` decoded (raw streams, and
  compressed ones with ``keep_decoded_frames``), or for a stream recorded compressed in
  ``frames/recorded/{stream}.parquet``, the stored frames' messages as recorded (``index``,
  ``format``, ``data``; ``release_layout.RECORDED_FRAME_SCHEMA``). Readers go through
  ``mmid.formats.frame_rows.open_frames``, which reads either.
- ``camera_info/{stream}.json``: the driver's camera_info, where the bag had one.
- ``report.json``: the ingest report (counts, repairs, layouts found).

Streams: ``d435i_color``, ``d435i_depth`` and ``davis`` frames; ``davis`` and ``evk4`` events;
``d435i_imu`` and ``davis_imu``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

EVENTS, IMU, FRAMES, CAMERA_INFO = "events", "imu", "frames", "camera_info"
REPORT = "report.json"


@dataclass(frozen=True)
class IngestLayout:
    """The paths of one recording's ingest directory ``root``."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def events_dir(self) -> Path:
        return self.root / EVENTS

    def events(self, cam: str) -> Path:
        return self.root / EVENTS / f"{cam}.parquet"

    def triggers(self, cam: str) -> Path:
        return self.root / EVENTS / f"{cam}_trigger.parquet"

    def event_meta(self, cam: str) -> Path:
        return self.root / EVENTS / f"{cam}.json"

    def event_index(self, cam: str) -> Path:
        return self.root / EVENTS / f"{cam}.index.npy"

    def event_packets(self, cam: str) -> Path:
        """Per message with events: its last event's time and its record time."""
        return self.root / EVENTS / f"{cam}.packets.parquet"

    @property
    def imu_dir(self) -> Path:
        return self.root / IMU

    def imu(self, name: str) -> Path:
        """IMU table of ``name`` (``d435i_imu`` or ``davis_imu``)."""
        return self.root / IMU / f"{name}.parquet"

    @property
    def frames_dir(self) -> Path:
        return self.root / FRAMES

    def frames(self, stream: str) -> Path:
        """The decoded frame stack ``(N, ...)`` of ``stream`` (where ingest wrote one; read
        frames through ``mmid.formats.frame_rows.open_frames``)."""
        return self.root / FRAMES / f"{stream}.npy"

    def recorded_frames(self, stream: str) -> Path:
        """A compressed stream's stored frames as their messages' bytes, in stack order
        (``release_layout.RECORDED_FRAME_SCHEMA``)."""
        return self.root / FRAMES / "recorded" / f"{stream}.parquet"

    def frame_index(self, stream: str) -> Path:
        """The frames' ``index``, ``t`` and ``t_record`` of ``stream``."""
        return self.root / FRAMES / f"{stream}.parquet"

    def camera_info(self, stream: str) -> Path:
        return self.root / CAMERA_INFO / f"{stream}.json"

    @property
    def report(self) -> Path:
        return self.root / REPORT
