"""The clock mapping of a recording (``work/{rec}/sync.json``): what sync writes and every
later stage reads.

A mapping is ``t_ref = offset_us + (1 + drift) * t_sensor`` onto the reference clock (the
D435i's), times in int64 microseconds. The document::

    {"reference": "d435i",
     "clocks": {"d435i": {"offset_us": 0, "drift": 0.0, "method": "reference"},
                "davis": {"offset_us": ..., "drift": ..., "method": "gyro_xcorr",
                          "evidence": {...}, "override": false},
                "evk4":  {..., "method": "event_rate_xcorr", ...}}}

An entry a manual offset replaced has ``"override": true`` and gains ``estimate`` (the
mapping it replaced, where there was one), ``override_reason`` and ``drift_source``. The
field names below are the document's; writer (``mmid.sync``) and readers use them, so
neither re-derives a key. Light imports only: numpy and the standard library.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmid.errors import SyncInputError
from mmid.formats.files import read_json

CLOCKS = ("d435i", "davis", "evk4")
REFERENCE = "d435i"

# The document's fields.
DOC_REFERENCE = "reference"
DOC_CLOCKS = "clocks"
# An entry's fields, in the order the writer puts them.
OFFSET_US = "offset_us"
DRIFT = "drift"
METHOD = "method"
EVIDENCE = "evidence"
OVERRIDE = "override"
ESTIMATE = "estimate"
OVERRIDE_REASON = "override_reason"
DRIFT_SOURCE = "drift_source"
# The evidence's normalised correlation peak height (per route for the EVK4: ``*.peak``),
# the figure the release's quality table reads.
EVIDENCE_PEAK = "peak"
# The line the mapping was made from: its offset (t_ref - t_sensor, µs) at the windows' middle
# (sensor clock, µs) and drift (ppm), its windows' length and number (so their span), and the
# mapping's stated uncertainty (µs, 1 sigma) at the recording's ends; the release QA checks
# the mapping against them.
EVIDENCE_OFFSET_MID = "offset_mid_us"
EVIDENCE_T_MID = "t_mid_sensor_us"
EVIDENCE_DRIFT_PPM = "drift_ppm"
EVIDENCE_WINDOW_US = "window_us"
EVIDENCE_WINDOWS = "windows_total"
EVIDENCE_ERROR_ENDS = "error_anywhere_stderr_us"
# What the rig session's drift (``mmid.sync.session``) is pooled from and what it rewrites: the
# drift measured before the prior and its error (ppm), the drift used and its error after the
# prior, what pinned it, the offset's error at the middle (µs) and half the windows' span
# (sensor µs, the reach of the drift's error); ``session_drift`` holds the pool's evidence.
EVIDENCE_DRIFT_FIT = "drift_fit_ppm"
EVIDENCE_DRIFT_FIT_STDERR = "drift_fit_stderr_ppm"
EVIDENCE_DRIFT_STDERR = "drift_stderr_ppm"
EVIDENCE_DRIFT_FROM = "drift_from"
EVIDENCE_OFFSET_STDERR = "offset_stderr_us"
EVIDENCE_HALF_SPAN = "half_span_us"
EVIDENCE_SESSION = "session_drift"

# How each clock was mapped.
METHOD_REFERENCE = "reference"
METHOD_GYRO = "gyro_xcorr"
METHOD_EVENT_RATE = "event_rate_xcorr"

# Where an overridden entry's drift comes from.
DRIFT_FROM_WINDOWS = "windows"
DRIFT_NONE = "none (set to 0)"


@dataclass(frozen=True)
class ClockMap:
    """``t_ref = offset_us + (1 + drift) * t_sensor``, times in int64 microseconds."""

    offset_us: float
    drift: float

    @classmethod
    def identity(cls) -> ClockMap:
        return cls(0.0, 0.0)

    def to_ref(self, t: np.ndarray | int) -> np.ndarray:
        """Sensor-clock times to the reference clock (float64 math, rounded to int64)."""
        t = np.asarray(t, dtype=np.float64)
        return np.rint(self.offset_us + (1.0 + self.drift) * t).astype(np.int64)

    def to_sensor(self, t_ref: np.ndarray | int) -> np.ndarray:
        """Reference-clock times to this sensor's clock: the inverse of ``to_ref``."""
        t_ref = np.asarray(t_ref, dtype=np.float64)
        return np.rint((t_ref - self.offset_us) / (1.0 + self.drift)).astype(np.int64)


# --- writing ------------------------------------------------------------------------------

def reference_entry() -> dict:
    """The reference clock's entry: mapped onto itself."""
    return {OFFSET_US: 0, DRIFT: 0.0, METHOD: METHOD_REFERENCE}


def clock_entry(clock: ClockMap, method: str, evidence: dict) -> dict:
    """An estimated clock's entry: the mapping (offset to 1 ns, drift to 1e-12), how it was
    found and the evidence for it."""
    return {OFFSET_US: round(float(clock.offset_us), 3), DRIFT: round(float(clock.drift), 12),
            METHOD: method, EVIDENCE: evidence, OVERRIDE: False}


def overridden_entry(entry: dict, clock: ClockMap, estimate: ClockMap | None, reason: str,
                     drift_source: str) -> dict:
    """``entry`` with its mapping replaced by ``clock`` (a manual offset): the estimate it
    replaced (None: there was none) and why are kept beside it."""
    entry = dict(entry)
    if estimate is not None:
        entry[ESTIMATE] = {OFFSET_US: round(estimate.offset_us, 3),
                           DRIFT: round(estimate.drift, 12)}
    entry.update({OFFSET_US: round(clock.offset_us, 3), DRIFT: round(clock.drift, 12),
                  OVERRIDE: True, OVERRIDE_REASON: reason, DRIFT_SOURCE: drift_source})
    return entry


def sync_document(clocks: dict[str, dict]) -> dict:
    """The sync.json document of a recording's entries (clock name -> entry)."""
    return {DOC_REFERENCE: REFERENCE, DOC_CLOCKS: clocks}


# --- reading ------------------------------------------------------------------------------

def read_sync_document(path: str | Path) -> dict:
    """A recording's sync.json, checked to map the reference clock."""
    path = Path(path)
    try:
        doc = read_json(path)
    except (OSError, ValueError) as exc:
        raise SyncInputError(f"{path}: cannot read the sync file: {exc}") from exc
    clocks = doc.get(DOC_CLOCKS) if isinstance(doc, dict) else None
    if not isinstance(clocks, dict) or REFERENCE not in clocks:
        raise SyncInputError(f"{path}: no 'clocks' mapping with the reference clock "
                             f"{REFERENCE!r}")
    return doc


def entry_clock(entry: dict) -> ClockMap:
    """One entry's mapping (KeyError, TypeError or ValueError where it has none)."""
    return ClockMap(float(entry[OFFSET_US]), float(entry[DRIFT]))


def load_sync(path: str | Path) -> dict[str, ClockMap]:
    """The clock mappings of a recording's ``sync.json``: clock name -> ClockMap."""
    path = Path(path)
    clocks = read_sync_document(path)[DOC_CLOCKS]
    out: dict[str, ClockMap] = {}
    for name, entry in clocks.items():
        try:
            out[name] = entry_clock(entry)
        except (KeyError, TypeError, ValueError) as exc:
            raise SyncInputError(f"{path}: clocks.{name}: needs numeric offset_us and drift "
                                 f"({exc!r})") from exc
    return out


read_clock_mapping = load_sync
