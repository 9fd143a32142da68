"""The quality gate: every figure of a mapping's evidence judged against its threshold.

A failed check is a value, ``GateFailure(check, message)``: code decides on the ``check``
(which failures void a drift, which concern only an offset), the message is for the person
reading the log, the figure or sync.json's ``override_reason``. Once the recording attributes
a failure to a clock (and the route that measured it) it renders as ``"davis (davis: gyro
|omega|): peak height 0.144 < 0.7"``.

A mapping is refused rather than bent into shape when the windows say it is wrong: a fitted
drift beyond ``max_drift_ppm`` by more than twice its standard error (no crystal clock drifts
so far; a locked-on wrong feature or a warped stream does), fewer than
``min_window_fraction`` of the windows agreeing (a clock jump part way through), or a stated
uncertainty at the ends of the recording above ``max_error_stderr_us``. A drift the windows
pin poorly (short recordings) is shrunk towards 0 by a Gaussian prior (``drift_prior_ppm``,
``mmid.sync.drift``) and its evidence states the posterior: ``drift_stderr_ppm`` (after the
prior; the raw fit is ``drift_fit_ppm`` +/- ``drift_fit_stderr_ppm``), ``drift_from``
(windows, prior, or both) and ``error_anywhere_stderr_us`` (1 sigma at the ends of the
recording).
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass

import numpy as np

from mmid.formats.clock_mapping import EVIDENCE_PEAK
from mmid.sync.correlation import Peak
from mmid.sync.drift import LineFit


class Check(enum.Enum):
    """The checks of the gate, one per figure and threshold (the option that sets it)."""

    NO_OVERLAP = "no_overlap"  # no lag in range where the two signals overlap (lag_range_s)
    PEAK_AT_EDGE = "peak_at_edge"  # the highest peak lies on the lag range's edge
    PEAK_HEIGHT = "peak_height"  # min_gyro_peak, min_event_peak, min_gyro_event_peak
    PEAK_RATIO = "peak_ratio"  # min_peak_ratio
    PEAK_WIDTH = "peak_width"  # max_peak_width_ms
    MOTION = "motion"  # min_motion_rad_s
    CLEAR_WINDOWS = "clear_windows"  # too few windows with a clear peak for a line (min_windows)
    CONSISTENT_WINDOWS = "consistent_windows"  # too few windows consistent with it (min_windows)
    WINDOW_FRACTION = "window_fraction"  # min_window_fraction
    RESIDUAL = "residual"  # max_residual_us
    OFFSET_STDERR = "offset_stderr"  # max_offset_stderr_us
    DRIFT = "drift"  # max_drift_ppm
    MAPPING_UNCERTAINTY = "mapping_uncertainty"  # max_error_stderr_us
    NO_DAVIS_IMU = "no_davis_imu"
    NO_DAVIS_EVENTS = "no_davis_events"
    LOOP_CLOSURE = "loop_closure"  # max_loop_closure_us


# Failures of the EVK4's gyro drift route that concern only its offset (it has no prior and a
# contrast-threshold lag of its own), not its drift: the route is still used for the drift.
OFFSET_ONLY = frozenset({Check.MAPPING_UNCERTAINTY, Check.OFFSET_STDERR, Check.RESIDUAL})

# Failures that say the windows' line does not hold: a manual offset then replaces the
# estimate without its drift. The others (the global peak, the motion, the uncertainty at
# the ends, the loop closure) leave the windows' drift standing.
DRIFT_UNSOUND = frozenset({Check.CLEAR_WINDOWS, Check.CONSISTENT_WINDOWS,
                           Check.WINDOW_FRACTION, Check.RESIDUAL, Check.OFFSET_STDERR,
                           Check.DRIFT})


@dataclass(frozen=True)
class GateFailure:
    """A check the evidence failed, with the message saying by how much."""

    check: Check
    message: str
    clock: str | None = None  # the clock whose mapping failed, once attributed
    route: str | None = None  # the estimate that measured it, e.g. "davis: gyro |omega|"

    def __str__(self) -> str:
        if self.clock is None:
            return self.message
        if self.route is None:
            return f"{self.clock}: {self.message}"
        return f"{self.clock} ({self.route}): {self.message}"

    def of(self, clock: str, route: str | None = None) -> GateFailure:
        """This failure attributed to ``clock`` (and the route that measured it)."""
        return dataclasses.replace(self, clock=clock, route=route)


def any_of(failures: list[GateFailure], checks: frozenset[Check]) -> bool:
    return any(f.check in checks for f in failures)


def render(failures: list[GateFailure], sep: str) -> str:
    """The failures as the log and sync.json show them, joined by ``sep``."""
    return sep.join(str(f) for f in failures)


# --- the global correlation -----------------------------------------------------------------

def no_overlap(centre_us: float, opts: dict) -> GateFailure:
    return GateFailure(Check.NO_OVERLAP, "no overlap between the two signals within the lag "
                       f"range {centre_us / 1e6:+.3f} s +/- {opts['lag_range_s']} s")


def peak_evidence(peak: Peak) -> dict:
    """The global correlation peak's figures, as sync.json's evidence records them."""
    return {EVIDENCE_PEAK: round(peak.height, 4), "peak_offset_us": round(peak.offset_us, 1),
            "sharpness_per_ms2": round(peak.sharpness_per_ms2, 6),
            "width_us": round(peak.width_us, 1), "second_peak": round(peak.second, 4),
            "second_peak_offset_us": round(peak.second_offset_us, 1),
            "peak_ratio": round(peak.ratio, 3)}


def judge_peak(peak: Peak, min_peak: float, opts: dict) -> list[GateFailure]:
    """The global peak: inside the lag range, high, clear of the second peak, narrow."""
    out = []
    if peak.at_edge:
        out.append(GateFailure(Check.PEAK_AT_EDGE, "peak at the edge of the lag range "
                               f"({peak.offset_us / 1e6:+.3f} s; sync.lag_range_s)"))
    if peak.height < min_peak:
        out.append(GateFailure(Check.PEAK_HEIGHT, f"peak height {peak.height:.3f} < {min_peak}"))
    if peak.ratio < float(opts["min_peak_ratio"]):
        out.append(GateFailure(Check.PEAK_RATIO, f"peak ratio {peak.ratio:.2f} < "
                               f"{opts['min_peak_ratio']} (second peak {peak.second:.3f} at "
                               f"{peak.second_offset_us / 1e6:+.4f} s; sync.min_peak_ratio)"))
    if peak.width_us > float(opts["max_peak_width_ms"]) * 1000.0:
        out.append(GateFailure(Check.PEAK_WIDTH, f"peak width {peak.width_us / 1000:.1f} ms > "
                               f"{opts['max_peak_width_ms']} ms (sync.max_peak_width_ms)"))
    return out


def too_little_motion(motion: float, opts: dict) -> GateFailure | None:
    """The DAVIS route's motion: the std of the reference |omega| (rad/s)."""
    if motion < float(opts["min_motion_rad_s"]):
        return GateFailure(Check.MOTION, f"too little motion: std of |omega| {motion:.3f} "
                           f"rad/s < {opts['min_motion_rad_s']} rad/s (sync.min_motion_rad_s)")
    return None


# --- the windows and their line -------------------------------------------------------------

def too_few_clear_windows(used: int, total: int, min_window_peak: float,
                          n_min: int) -> GateFailure:
    return GateFailure(Check.CLEAR_WINDOWS, f"only {used} of {total} windows with a clear "
                       f"peak (>= {min_window_peak}) < {n_min} (sync.min_windows)")


def judge_line(fit: LineFit, raw: LineFit, own: LineFit, n_windows: int, stderr: float,
               err_any: float, opts: dict) -> list[GateFailure]:
    """The windows' line: enough windows consistent with it, a small residual, a plausible
    drift, a small uncertainty. ``fit`` is the line used (after the prior), ``raw`` before
    the prior, ``own`` the windows' own (before another route's drift joined it), ``stderr``
    the offset's standard error and ``err_any`` the mapping's at the ends of the recording."""
    out = []
    n_min = int(opts["min_windows"])
    inliers = int(fit.inliers.sum())
    if fit.inliers.sum() < n_min:
        out.append(GateFailure(Check.CONSISTENT_WINDOWS, f"only {inliers} consistent windows "
                               f"< {n_min} (sync.min_windows)"))
    # Windows that found no peak near the global offset may be a clock that jumped part
    # way through, not just rest: too many of them and the line describes only part of
    # the recording.
    used = float(fit.inliers.sum()) / max(n_windows, 1)
    if used < float(opts["min_window_fraction"]):
        out.append(GateFailure(Check.WINDOW_FRACTION, f"only {inliers} of {n_windows} windows "
                               f"agree with the offset ({used:.0%} < "
                               f"{float(opts['min_window_fraction']):.0%}; a clock jump or long "
                               "rest; sync.min_window_fraction)"))
    if fit.residual_us > float(opts["max_residual_us"]):
        out.append(GateFailure(Check.RESIDUAL, f"residual after the drift fit "
                               f"{fit.residual_us:.0f} us > {opts['max_residual_us']} us "
                               "(sync.max_residual_us)"))
    if stderr > float(opts["max_offset_stderr_us"]):
        out.append(GateFailure(Check.OFFSET_STDERR, f"offset standard error {stderr:.0f} us > "
                               f"{opts['max_offset_stderr_us']} us (sync.max_offset_stderr_us)"))
    # A crystal clock drifts by tens of ppm: a fit that is beyond max_drift_ppm by more
    # than twice its own uncertainty is a wrong alignment (a drifting lobe, windows
    # locked on different features), not a clock; shrinking it would hide that. The
    # windows' own line is judged too: a joint error grown by a disagreement must not
    # let an implausible line pass.
    for line, which in ((raw, ""), (own, " (these windows alone)")):
        excess = abs(line.slope) - 2.0 * line.slope_stderr \
            if np.isfinite(line.slope_stderr) else abs(line.slope)
        if excess * 1e6 > float(opts["max_drift_ppm"]):
            out.append(GateFailure(Check.DRIFT, f"drift {line.slope * 1e6:.1f} +/- "
                                   f"{line.slope_stderr * 1e6:.1f} ppm{which} beyond +/- "
                                   f"{opts['max_drift_ppm']} ppm, implausible for a clock "
                                   "(sync.max_drift_ppm)"))
            break
    if err_any > float(opts["max_error_stderr_us"]):
        out.append(GateFailure(Check.MAPPING_UNCERTAINTY, f"mapping uncertainty {err_any:.0f} us "
                               "(1 sigma, at the ends of the recording) > "
                               f"{opts['max_error_stderr_us']} us (sync.max_error_stderr_us)"))
    return out


# --- the recording ----------------------------------------------------------------------------

def no_davis_imu() -> GateFailure:
    return GateFailure(Check.NO_DAVIS_IMU, "no DAVIS IMU (imu/davis_imu.parquet) to correlate",
                       "davis")


def no_davis_events() -> GateFailure:
    return GateFailure(Check.NO_DAVIS_EVENTS, "no DAVIS events (events/davis.parquet) to "
                       "correlate", "evk4")


def loop_closure(loop: float | None, opts: dict) -> GateFailure | None:
    """The EVK4's two routes' offsets (µs apart at the middle of its span) must agree."""
    if loop is not None and loop > float(opts["max_loop_closure_us"]):
        return GateFailure(Check.LOOP_CLOSURE, f"the two routes disagree by {loop:.0f} us > "
                           f"{opts['max_loop_closure_us']} us (loop closure; "
                           "sync.max_loop_closure_us)", "evk4")
    return None
