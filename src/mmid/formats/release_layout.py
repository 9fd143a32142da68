"""The release folder (``release/{version}/``): what export and release write, and readers read.

One place for its file names and table schemas, so the writers (``mmid.export``,
``mmid.release``) and the readers (``mmid release``'s verify, ``mmid.dataset``) cannot drift
apart. Names inside a recording folder are relative to it (they are its ``files.json`` keys):

- ``events/{cam}.parquet`` (:data:`EVENT_SCHEMA`), ``events/{cam}.index.npy`` its millisecond
  index, ``events/{cam}.json`` its description, ``events/{cam}_trigger.parquet``
  (:data:`TRIGGER_SCHEMA`) the camera's trigger pulses;
- ``imu/{imu}.parquet`` (:data:`IMU_SCHEMA`);
- ``frames/{stream}.npy`` the frames decoded, or, for a stream recorded compressed (JPEG or PNG
  colour, compressedDepth), ``frames/recorded/{stream}.parquet`` (:data:`RECORDED_FRAME_SCHEMA`)
  its messages' bytes as recorded instead (``export.frames_as_recorded``);
  ``frames/{stream}.parquet`` (:data:`FRAME_SCHEMA`) their timestamps,
  ``frames/{stream}.json`` their intrinsics;
- ``samples/{cam}.parquet`` (:data:`SAMPLE_SCHEMA`) the sample index, ``samples/{cam}.json``
  the members and render parameters, ``samples/{cam}/{i:06d}.npz`` one file per sample;
- ``sync.json``, ``calibration.json``, ``ingest_report.json``, ``meta.json``, ``files.json``.

Release-wide, beside ``recordings/{rec}/``: ``splits/{split}.txt``, ``manifest.json``,
``README.md``, ``croissant.json``, ``stats.md``, ``stats.json``, ``qa.md`` and ``SHA256SUMS``
(``baseline/SHA256SUMS`` lists the baseline's files, where it ran). Every time is int64
microseconds in the reference (D435i) clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa

from mmid.formats.sample_layout import sample_file_name  # render names them; export links them

SPLITS = ("train", "val", "test")

# ---------------------------------------------------------------- release-wide names

RECORDINGS = "recordings"
SPLITS_DIR = "splits"
MANIFEST = "manifest.json"
CARD = "README.md"
CROISSANT = "croissant.json"
STATS_MD = "stats.md"
STATS_JSON = "stats.json"
QA_MD = "qa.md"
SHA256SUMS = "SHA256SUMS"
BASELINE_DIR = "baseline"
BASELINE_SUMS = f"{BASELINE_DIR}/{SHA256SUMS}"


def split_list(split: str) -> str:
    """The recording ids of ``split``, one per line."""
    return f"{SPLITS_DIR}/{split}.txt"


def recording_dir(rec: str) -> str:
    return f"{RECORDINGS}/{rec}"


# What the release build writes beside the recordings (SHA256SUMS apart: written last).
AGGREGATE_FILES = (MANIFEST, CARD, CROISSANT, STATS_MD, STATS_JSON, QA_MD) + tuple(
    split_list(s) for s in SPLITS)

# ---------------------------------------------------------------- names inside a recording

EVENTS, IMU, FRAMES, SAMPLES = "events", "imu", "frames", "samples"
META = "meta.json"
SYNC = "sync.json"
CALIBRATION = "calibration.json"
INGEST_REPORT = "ingest_report.json"
FILES = "files.json"  # size, sha256 and rows/shape/members of every other file


def event_table(cam: str) -> str:
    return f"{EVENTS}/{cam}.parquet"


def event_index(cam: str) -> str:
    """``index[k]`` = first row at or after ``index_t0_us + k * index_step_us``, then the count."""
    return f"{EVENTS}/{cam}.index.npy"


def event_meta(cam: str) -> str:
    return f"{EVENTS}/{cam}.json"


def trigger_table(cam: str) -> str:
    return f"{EVENTS}/{cam}_trigger.parquet"


def imu_table(imu: str) -> str:
    return f"{IMU}/{imu}.parquet"


def frame_stack(stream: str) -> str:
    """The frames ``(N, ...)`` as recorded."""
    return f"{FRAMES}/{stream}.npy"


def frame_table(stream: str) -> str:
    return f"{FRAMES}/{stream}.parquet"


RECORDED = "recorded"


def recorded_frames(stream: str) -> str:
    """A compressed stream's messages as recorded: ``index`` (the frame's row, as in
    :func:`frame_table`), ``format`` and ``data`` (the message's own fields)."""
    return f"{FRAMES}/{RECORDED}/{stream}.parquet"


def frame_meta(stream: str) -> str:
    return f"{FRAMES}/{stream}.json"


def sample_table(cam: str) -> str:
    """The sample index of ``cam``."""
    return f"{SAMPLES}/{cam}.parquet"


def sample_meta(cam: str) -> str:
    return f"{SAMPLES}/{cam}.json"


def sample_dir(cam: str) -> str:
    return f"{SAMPLES}/{cam}"


def sample_file(cam: str, i: int) -> str:
    return f"{sample_dir(cam)}/{sample_file_name(i)}"


# Globs over a recording folder, for the readers that check every file of a kind.
TRIGGER_SUFFIX = "_trigger.parquet"
EVENT_INDEX_SUFFIX = ".index.npy"
EVENT_INDEX_GLOB = f"{EVENTS}/*{EVENT_INDEX_SUFFIX}"
SAMPLE_META_GLOB = f"{SAMPLES}/*.json"


def sample_files_glob(cam: str) -> str:
    return f"{sample_dir(cam)}/*.npz"


# ---------------------------------------------------------------- table schemas

IMU_COLUMNS = ("gx", "gy", "gz", "ax", "ay", "az")

# Events never hold nulls: required fields spare the writer and every reader the definition
# levels (a sixth of export's time for the events).
EVENT_SCHEMA = pa.schema([pa.field(k, ty, nullable=False) for k, ty in
                          (("t", pa.int64()), ("x", pa.uint16()), ("y", pa.uint16()),
                           ("p", pa.uint8()))])
TRIGGER_SCHEMA = pa.schema([("t", pa.int64()), ("p", pa.uint8()), ("id", pa.uint8())])
IMU_SCHEMA = pa.schema([("t", pa.int64())] + [(c, pa.float64()) for c in IMU_COLUMNS])
FRAME_SCHEMA = pa.schema([("index", pa.int64()), ("t", pa.int64())])
RECORDED_FRAME_SCHEMA = pa.schema([("index", pa.int64()), ("format", pa.string()),
                                   ("data", pa.binary())])
SAMPLE_SCHEMA = pa.schema([("sample", pa.int64()), ("t_ref", pa.int64()),
                           ("depth_frame", pa.int64()), ("rgb_frame", pa.int64()),
                           ("valid_fraction", pa.float64()), ("file", pa.string())])

# Which schema each Parquet table of a recording has, by glob; the trigger tables match the
# events' glob too and are told apart by TRIGGER_SUFFIX.
TABLE_SCHEMAS = ((f"{EVENTS}/*{TRIGGER_SUFFIX}", TRIGGER_SCHEMA),
                 (f"{EVENTS}/*.parquet", EVENT_SCHEMA),
                 (f"{IMU}/*.parquet", IMU_SCHEMA), (f"{FRAMES}/*.parquet", FRAME_SCHEMA),
                 (f"{FRAMES}/{RECORDED}/*.parquet", RECORDED_FRAME_SCHEMA),
                 (f"{SAMPLES}/*.parquet", SAMPLE_SCHEMA))


@dataclass(frozen=True)
class ReleaseLayout:
    """The paths of one release folder ``root``."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def recordings_dir(self) -> Path:
        return self.root / RECORDINGS

    def recording(self, rec: str) -> Path:
        """The folder of recording ``rec``; join it with the names above."""
        return self.root / recording_dir(rec)

    def split_list(self, split: str) -> Path:
        return self.root / split_list(split)

    @property
    def sums(self) -> Path:
        return self.root / SHA256SUMS

    @property
    def baseline_sums(self) -> Path:
        return self.root / BASELINE_SUMS

    @property
    def manifest(self) -> Path:
        return self.root / MANIFEST
