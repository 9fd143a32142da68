"""sync: every sensor clock of a recording mapped onto the reference clock (the D435i's).

A mapping is ``t_ref = offset_us + (1 + drift) * t_sensor`` (``mmid.formats.clock_mapping``,
docs/ARCHITECTURE.md). The DAVIS clock is found by cross-correlating the gyro rate norms of
the two IMUs (the norm does not depend on the unknown rotation between them), the EVK4 clock
(no IMU) by correlating its event rate with the DAVIS event rate over the view both cameras
share, checked against a second route through the gyro norm.

``run_sync(ingest_dir, out_json, figure, options, manual, rig)`` writes a recording's clocks
measured alone (``work/{rec}/sync_measured.json``) and its QA figure; weak evidence without a
manual offset raises ``SyncEvidenceWeak``. ``run_session_sync(rec, measured, out_json,
options)`` then writes ``work/{rec}/sync.json``, every later stage's clocks: the DAVIS and EVK4
drift fitted across the recording's rig session (``session``; a session of one recording is
left as measured).
``synchronize(...)`` is the same on streams in memory. Modules:

- ``inputs``: IMU tables and event streams of the ingest directory (``Imu``, ``EventStream``);
- ``views``: the pixels of each event camera whose ray the other sees too (the rig's mounting);
- ``signals``: signals on uniform grids (resampled gyro norms, binned events, filters);
- ``correlation``: the offset search (normalized cross-correlation, peaks, windows);
- ``drift``: the robust line through the windows, joined drifts, the prior;
- ``record_times``: the DAVIS drift from the bag's record times (the lower envelope of
  record time minus stamp against the host clock both IMUs share);
- ``estimators``: the DAVIS and EVK4 mappings (the method, in its docstring);
- ``gate``: the quality gate, its checks as values (``Check``, ``GateFailure``);
- ``mappings``: all mappings of a recording, manual offsets (``synchronize``);
- ``session``: the rig session's drift, pooled over its recordings (``pool_session``);
- ``figure``: the QA figure; ``stage``: ``run_sync``; ``options``: the config section.

CLI: ``mmid sync INGEST_DIR OUT_JSON [--figure PNG] [--config config.yaml] [--rig rig.yaml]``. The clock
mapping (``ClockMap``, ``load_sync``) and the sample definition (``sample_times``) are
re-exported from ``mmid.formats`` for the stages that read them.
"""

from __future__ import annotations

from mmid.formats.clock_mapping import CLOCKS, REFERENCE, ClockMap, load_sync
from mmid.formats.sample_times import nearest_frames, sample_times
from mmid.sync.figure import plot_sync
from mmid.sync.gate import Check, GateFailure
from mmid.sync.inputs import EventStream, Imu, read_imu
from mmid.sync.mappings import SyncResult, synchronize
from mmid.sync.options import DEFAULT_OPTIONS, MANUAL_COLUMNS, load_options, manual_offsets
from mmid.sync.session import pool_session, run_session_sync
from mmid.sync.stage import run_sync

__all__ = [
    "CLOCKS", "DEFAULT_OPTIONS", "MANUAL_COLUMNS", "REFERENCE", "Check", "ClockMap",
    "EventStream", "GateFailure", "Imu", "SyncResult", "load_options", "load_sync",
    "manual_offsets", "nearest_frames", "plot_sync", "pool_session", "read_imu",
    "run_session_sync", "run_sync", "sample_times", "synchronize",
]
