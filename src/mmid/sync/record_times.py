"""The drift from the bag's record times: a measurement of a sensor's drift that does not need
any motion.

Every message carries two times: its header stamp (the sensor's clock when the sample was
taken) and its record time (the host's clock when the recorder got it). Their difference is
the sensor's offset and drift against the host plus the transport delay, a floor (the
latency) with one-sided jitter above it: a message is never recorded before it exists. So the
lower envelope of ``record time - stamp`` along the recording is a straight line whose slope
is the sensor clock's drift against the host. Two sensors' slopes against the one host clock
give their drift against each other, the host's own drift cancelling (it is common to both).
Over a 5 s recording the envelope pins the drift to a few ppm, where the
correlation windows, which need motion and see its noise, pin it only to tens of ppm
(benchmarks/history/sync.md), so the offset measured in the middle no longer drifts away
towards the recording's ends.

The envelope is found as the minimum of each block of ``RECORD_BLOCK_US`` and a robust line
through the minima (``huber_line``), whose residual sets the stated error: a latency floor
that changes along the recording (a loaded host) or a host clock stepped part way through
(NTP) shows as scatter, and the measurement then weighs little where it is joined with the
windows' drift (``mmid.sync.drift.join_drift``).
"""

from __future__ import annotations

import numpy as np

from mmid.sync.drift import LineFit, huber_line
from mmid.sync.inputs import Imu

# Blocks of a quarter second: a 200 Hz IMU puts 50 messages in each, whose earliest-arriving
# one lies within about jitter / 50 of the latency floor; a 5 s recording gives 20 of them,
# enough for the robust line to set aside a stalled stretch. Measured on the synthetic model
# (800 us exponential jitter), 0.25 and 0.5 s blocks both give 1-4 ppm on 5 s recordings.
RECORD_BLOCK_US = 250_000.0
# Fewer blocks than this and the line's robustness (and its stated error) mean little.
MIN_RECORD_BLOCKS = 8
# A block needs this many messages for its minimum to reach near the floor.
MIN_BLOCK_MESSAGES = 10


def envelope_line(t: np.ndarray, t_record: np.ndarray,
                  block_us: float = RECORD_BLOCK_US) -> LineFit | None:
    """The lower envelope of ``t_record - t`` against ``t`` (both µs): a robust line through
    each block's minimum. None when fewer than ``MIN_RECORD_BLOCKS`` blocks have enough
    messages."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(t_record, dtype=np.float64) - t
    block = np.floor((t - t[0]) / block_us).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(block) != 0])
    xs, ys = [], []
    for seg in np.split(np.arange(t.size), starts[1:]):
        if seg.size < MIN_BLOCK_MESSAGES:
            continue
        i = seg[int(np.argmin(y[seg]))]
        xs.append(t[i])
        ys.append(y[i])
    if len(xs) < MIN_RECORD_BLOCKS:
        return None
    return huber_line(np.array(xs), np.array(ys), floor=1.0)


def record_time_drift(ref: Imu, sensor: Imu) -> tuple[float, float, dict] | None:
    """The drift of ``sensor``'s clock against ``ref``'s from both IMUs' record times, its
    standard error, and the evidence; None where either IMU has no record times or too few
    blocks."""
    if ref.t_record is None or sensor.t_record is None:
        return None
    return stamps_drift(ref, sensor.t, sensor.t_record)


def stamps_drift(ref: Imu, t: np.ndarray, t_record: np.ndarray
                 ) -> tuple[float, float, dict] | None:
    """:func:`record_time_drift` for any sensor's messages: their stamps ``t`` (its clock)
    and record times (µs). An event camera's message is sent after its last event, so its
    last event's time stands for the stamp (``events/{cam}.packets.parquet``)."""
    if ref.t_record is None or len(t) == 0:
        return None
    line_s = envelope_line(t, t_record)
    line_r = envelope_line(ref.t, ref.t_record)
    if line_s is None or line_r is None:
        return None
    # t_host = a_s + (1 + k_s) t_sensor and t_host = a_r + (1 + k_r) t_ref, so
    # t_ref = ... + (1 + k_s) / (1 + k_r) t_sensor.
    drift = (1.0 + line_s.slope) / (1.0 + line_r.slope) - 1.0
    stderr = float(np.hypot(line_s.slope_stderr, line_r.slope_stderr))
    ev = {"drift_ppm": round(drift * 1e6, 4), "drift_stderr_ppm": round(min(stderr * 1e6, 1e9), 4),
          "sensor_vs_host_ppm": round(line_s.slope * 1e6, 4),
          "reference_vs_host_ppm": round(line_r.slope * 1e6, 4),
          "blocks": [int(line_s.inliers.size), int(line_r.inliers.size)],
          "envelope_residual_us": [round(line_s.residual_us, 2), round(line_r.residual_us, 2)]}
    return drift, stderr, ev
