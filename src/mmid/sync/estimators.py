"""The estimators: one clock mapping from the correlation of two signals (``estimate_clock``),
the DAVIS clock from the two IMUs' gyro norms (``estimate_davis``) and the EVK4 clock from its
event rate by two routes (``estimate_evk4``).

Each correlation is global first (the offset, over a plausible lag range), then repeated in
short windows along the recording whose offsets a robust line turns into offset and drift.
Every mapping carries its evidence (peak height, sharpness, width, ratio to the second peak,
window spread, residual, standard errors); weak evidence fails the gate (``mmid.sync.gate``)
unless the sequence sheet gives a manual offset. Event rates are compared as log rates with
their slow part removed, since the two cameras see different parts of the scene and so differ
by a slowly changing gain.

The DAVIS drift is measured a second way, without motion: from the bag's record times
(``mmid.sync.record_times``; the lower envelope of record time minus stamp of each IMU against
the host clock both share), which pins it to a few ppm in 5 s where the windows pin it to tens;
the two are joined (``join_drift``) unless they disagree grossly (``MAX_RECORD_ROUTE_SIGMA``),
so the offset measured in the middle holds to the recording's ends.

The EVK4's gyro route gives no offset of its own, only a check on the lobe: an event rate
trails the motion that causes it by a few ms (after the motion reverses, a pixel must change
by one to two contrast thresholds before it fires again; the synthetic recordings show 4 ms
at threshold 0.3 and 1.6 ms at 0.1, whatever the render rate), which the event-rate route,
where both cameras share the effect, does not see. That lag is steady along a recording, so
the gyro route's windows do measure the drift: the EVK4's drift joins them with the
event-rate route's (``join_drift``; that route's drift inherits the DAVIS drift's error), and
``drift_fit_ppm`` is then the joint drift before the prior (``drift_windows_ppm``: the
event-rate route alone; ``gyro_drift_route``: the other; ``drift_routes_sigma``: how far
apart they are).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mmid.formats.clock_mapping import (
    EVIDENCE_DRIFT_FIT,
    EVIDENCE_DRIFT_FIT_STDERR,
    EVIDENCE_DRIFT_FROM,
    EVIDENCE_DRIFT_PPM,
    EVIDENCE_DRIFT_STDERR,
    EVIDENCE_ERROR_ENDS,
    EVIDENCE_HALF_SPAN,
    EVIDENCE_OFFSET_MID,
    EVIDENCE_OFFSET_STDERR,
    EVIDENCE_T_MID,
    EVIDENCE_WINDOW_US,
    EVIDENCE_WINDOWS,
    ClockMap,
)
from mmid.sync import gate
from mmid.sync.correlation import Peak, Windows, find_peak, ncc_lags, window_offsets
from mmid.sync.drift import (
    LineFit,
    apply_drift_prior,
    drift_from,
    error_anywhere,
    huber_line,
    join_drift,
)
from mmid.sync.gate import GateFailure
from mmid.sync.inputs import EventStream, Imu
from mmid.sync.record_times import record_time_drift, stamps_drift
from mmid.sync.signals import (
    Series,
    event_counts,
    grid,
    gyro_series,
    highpass,
    light_changes,
    per_stretch_gain,
    smooth,
    without,
)


@dataclass(frozen=True)
class Estimate:
    """One clock mapping found by correlation, with the evidence for it."""

    name: str  # e.g. "davis: gyro |omega|"
    offsets_us: np.ndarray  # the global correlation curve
    ncc: np.ndarray
    peak: Peak | None
    windows: Windows | None
    fit: LineFit | None
    clock: ClockMap | None
    evidence: dict
    failures: list[GateFailure]


def estimate_clock(a: Series, b: Series, name: str, centre_us: float, opts: dict,
                   min_peak: float, min_window_peak: float, windows: bool = True,
                   combine: Callable[[LineFit], tuple[LineFit, dict]] | None = None
                   ) -> Estimate:
    """Mapping of b's clock onto a's clock from the correlation of the two signals.

    The global correlation over ``centre_us +/- lag_range_s`` finds the offset; windows
    along the recording then give local offsets and a robust line through them the drift.
    ``failures`` lists every evidence figure below its threshold (empty: the mapping holds).
    Without ``windows`` only the offset is estimated (drift 0). ``combine`` turns the
    windows' line into the one to use, before the prior, and adds evidence (the EVK4 joins
    an independent measurement of its drift: ``join_drift``).
    """
    step = a.step
    base = a.t0 - b.t0
    lc = int(round((centre_us - base) / step))
    m = int(np.ceil(float(opts["lag_range_s"]) * 1e6 / step))
    lags = np.arange(lc - m, lc + m + 1)
    offs = base + lags * step
    shorter = min(int(a.valid.sum()), int(b.valid.sum()))
    r = ncc_lags(a, b, lags, max(int(float(opts["min_overlap"]) * shorter), 3))
    peak = find_peak(offs, r)
    ev: dict = {}
    if peak is None:
        return Estimate(name, offs, r, None, None, None, None, ev,
                        [gate.no_overlap(centre_us, opts)])
    ev.update(gate.peak_evidence(peak))
    failures = gate.judge_peak(peak, min_peak, opts)
    if not windows:
        return Estimate(name, offs, r, peak, None, None, ClockMap(peak.offset_us, 0.0), ev,
                        failures)
    # Windows: as long as configured, but short enough to give min_windows of them.
    t_lo = max(a.t0, b.t0 + peak.offset_us)
    t_hi = min(a.times[-1], b.times[-1] + peak.offset_us)
    span = max(t_hi - t_lo, 0.0)
    n_min = int(opts["min_windows"])
    length = min(float(opts["window_s"]) * 1e6, span / max(n_min, 1))
    length = max(length, 20 * step)
    win = window_offsets(a, b, peak.offset_us, length, float(opts["window_search_ms"]) * 1000.0,
                         min_window_peak)
    ev.update({EVIDENCE_WINDOW_US: round(length, 1), EVIDENCE_WINDOWS: int(win.ok.size),
               "windows_used": int(win.ok.sum())})
    if win.ok.sum() < max(n_min, 2):
        failures.append(gate.too_few_clear_windows(int(win.ok.sum()), win.ok.size,
                                                   min_window_peak, n_min))
        return Estimate(name, offs, r, peak, win, None, None, ev, failures)
    raw = huber_line(win.t_sensor[win.ok], win.offset_us[win.ok], win.info[win.ok],
                     floor=0.05 * step)
    own = raw
    if combine is not None:
        raw, extra = combine(raw)
        ev.update(extra)
    prior = float(opts["drift_prior_ppm"]) * 1e-6
    fit, post_se = apply_drift_prior(raw, prior)
    clock = fit.clock()
    good = win.offset_us[win.ok]
    # How well the line pins the offset: the windows' spread over their square root.
    stderr = fit.residual_us / np.sqrt(max(int(fit.inliers.sum()), 1))
    # The mapping's uncertainty anywhere in the recording: the offset's at the middle
    # plus the drift's over half the span (1 sigma).
    half = 0.5 * float(win.t_sensor.max() - win.t_sensor.min() + win.length_us)
    err_any = error_anywhere(float(stderr), post_se, half)
    ev.update({"window_spread_us": round(1.4826 * float(np.median(np.abs(good - np.median(good)))),
                                         2),
               "residual_us": round(fit.residual_us, 2),
               EVIDENCE_DRIFT_PPM: round(fit.slope * 1e6, 4),
               EVIDENCE_DRIFT_FIT: round(raw.slope * 1e6, 4),
               EVIDENCE_DRIFT_FIT_STDERR: round(min(raw.slope_stderr * 1e6, 1e9), 4),
               EVIDENCE_DRIFT_STDERR: round(min(post_se * 1e6, 1e9), 4),
               EVIDENCE_DRIFT_FROM: drift_from(post_se, prior),
               EVIDENCE_T_MID: round(fit.t_mid, 1), EVIDENCE_OFFSET_MID: round(fit.c0, 2),
               "windows_inliers": int(fit.inliers.sum()),
               EVIDENCE_OFFSET_STDERR: round(float(stderr), 2),
               EVIDENCE_HALF_SPAN: round(half, 1),
               EVIDENCE_ERROR_ENDS: round(err_any, 2)})
    failures += gate.judge_line(fit, raw, own, win.ok.size, stderr, err_any, opts)
    return Estimate(name, offs, r, peak, win, fit, clock, ev, failures)


# --------------------------------------------------------------------------------------------
# The DAVIS: gyro norms
# --------------------------------------------------------------------------------------------

def _gyro_pair(ref: Imu, sen: Imu, step: float, centre: float, opts: dict,
               offset: float | None) -> tuple[Series, Series]:
    """|omega| of both IMUs on grids that line up at ``centre``; with ``offset`` known
    roughly, the means are taken over the time both cover."""
    gap = float(opts["max_imu_gap_ms"]) * 1000.0
    sig = float(opts["gyro_smooth_ms"]) * 1000.0
    g0, n = grid(ref.t[0], ref.t[-1], step)
    h0, m = grid(sen.t[0], sen.t[-1], step, phase=-centre)
    span_a = span_b = None
    if offset is not None:
        lo, hi = max(ref.t[0], sen.t[0] + offset), min(ref.t[-1], sen.t[-1] + offset)
        if hi > lo:
            span_a, span_b = (lo, hi), (lo - offset, hi - offset)
    return (gyro_series(ref.t, ref.gyro, g0, step, n, gap, sig, span_a),
            gyro_series(sen.t, sen.gyro, h0, step, m, gap, sig, span_b))


def _lag_centre(ref: Imu, sen: Imu, opts: dict) -> float:
    if opts["lag_center"] == "record_time" and ref.t_record is not None \
            and sen.t_record is not None:
        # Both record times are the host clock, so their lags to the header stamps differ
        # by the clock offset (plus the difference of the transport latencies).
        return float(np.median(sen.t_record - sen.t) - np.median(ref.t_record - ref.t))
    return 0.0


# The record times' drift is left out where it disagrees with the windows' by more than this
# many standard errors: then one of the two routes is grossly wrong (a latency floor that
# creeps along the recording, a driver that buffers more and more), and the windows, which
# measure the motion itself, decide alone, as they did before the record times were used.
# Not less: the windows' stated error is optimistic by up to ~3x on the synthetic recordings
# (benchmarks/history/sync.md), and 20 seeds at 3-20 s disagree by up to 4.2 of it.
MAX_RECORD_ROUTE_SIGMA = 5.0


def _join_record_drift(fit: LineFit, by_records: tuple[float, float, dict] | None,
                       base_stderr: float = 0.0, other: tuple[float, float] | None = None,
                       max_residual_us: float | None = None) -> tuple[LineFit, dict]:
    """The windows' drift joined with the record times' (``mmid.sync.record_times``) and with
    ``other``, a further independent measurement of it (``join_drift``; ``base_stderr`` what
    the windows inherit). The record times are left out where they disagree with the windows by
    more than MAX_RECORD_ROUTE_SIGMA, and, given ``max_residual_us``, where their envelope
    scatters by more than that."""
    if by_records is None:
        return join_drift(fit, base_stderr, other)
    drift, stderr, ev = by_records
    own = float(np.hypot(fit.slope_stderr, base_stderr))
    z = abs(fit.slope - drift) / float(np.hypot(own, stderr)) if np.isfinite(own) else 0.0
    used = bool(z <= MAX_RECORD_ROUTE_SIGMA)
    route = {**ev, "sigma_from_windows": round(z, 3)}
    if max_residual_us is not None:
        scattered = bool(ev["envelope_residual_us"][0] > max_residual_us)
        used = used and not scattered
        route["envelope_scattered"] = scattered
    if used:
        # the independent measurements as one (inverse-variance)
        parts = [(drift, stderr)] + ([other] if other is not None else [])
        w = np.array([1.0 / max(se, 1e-15) ** 2 for _, se in parts])
        other = parts[0] if len(parts) == 1 else (
            float(sum(wi * d for wi, (d, _) in zip(w, parts, strict=True)) / w.sum()),
            float(1.0 / np.sqrt(w.sum())))
    line, extra = join_drift(fit, base_stderr, other)
    extra["record_time_route"] = {**route, "used_for_drift": used}
    return line, extra


def estimate_davis(ref: Imu, davis: Imu, opts: dict) -> Estimate:
    """DAVIS clock from the gyro norms: a first pass finds the offset, a second one repeats
    it with the gyro means taken over the common time span."""
    step = 1e6 / float(opts["rate_hz"])
    centre = _lag_centre(ref, davis, opts)
    a, b = _gyro_pair(ref, davis, step, centre, opts, None)
    first = estimate_clock(a, b, "davis: gyro |omega|", centre, opts,
                           float(opts["min_gyro_peak"]), float(opts["min_window_peak"]))
    if first.peak is None:
        return first
    a, b = _gyro_pair(ref, davis, step, centre, opts, first.peak.offset_us)
    by_records = record_time_drift(ref, davis) if opts["record_time_drift"] else None
    est = estimate_clock(a, b, "davis: gyro |omega|", centre, opts,
                         float(opts["min_gyro_peak"]), float(opts["min_window_peak"]),
                         combine=lambda fit: _join_record_drift(fit, by_records))
    motion = float(a.values[a.valid].std()) if a.valid.any() else 0.0
    est.evidence["motion_rad_s"] = round(motion, 4)
    est.evidence["lag_center_us"] = round(centre, 1)
    still = gate.too_little_motion(motion, opts)
    if still is not None:
        est.failures.insert(0, still)
    return est


# --------------------------------------------------------------------------------------------
# The EVK4: event rates
# --------------------------------------------------------------------------------------------

# The EVK4's drift route against the gyro norm: both signals as square roots (an event count
# is Poisson, and its square root has the same noise at any rate, so quiet and busy stretches
# weigh by what they say) with everything slower than this removed (the texture in view
# changes the rate's gain far more than it changes the motion's timing). Measured on the
# synthetic recordings (benchmarks/history/sync.md); module constants, not config options.
GYRO_DRIFT_HIGHPASS_MS = 30.0
GYRO_DRIFT_TRANSFORM = "sqrt"
# A lamp switched on or off fires the whole sensor at once: a burst in the event rate that no
# motion explains, so the routes against the gyro leave it out (the route against the DAVIS
# keeps it: both cameras see the same light at the same instant), and the light level
# between two switches sets the rate's gain, which those routes then divide out.
LIGHT_CHANGE_SHORT_MS = 2.0
LIGHT_CHANGE_LONG_MS = 50.0
LIGHT_CHANGE_RATIO = 4.0
LIGHT_CHANGE_PAD_MS = 100.0


# A topic is a FIFO: where messages come much faster than the transport's jitter (the
# prophesee driver's 100-us packets against ~1 ms of jitter), each waits behind the ones
# before it, few ever reach the latency floor, and the blocks' minima trace the queue, not a
# line: scattered by ~100 us on the synthetic rows and off by several times their stated
# error. 1-ms packets (metavision's evt3) scatter by 6-9 us and land within a few ppm.
MAX_EVENT_ENVELOPE_RESIDUAL_US = 30.0


def estimate_evk4(ref: Imu, davis_events: EventStream, evk4_events: EventStream,
                  davis_clock: ClockMap, opts: dict, davis_drift_stderr: float = 0.0,
                  evk4_view_events: EventStream | None = None
                  ) -> tuple[Estimate, Estimate, Estimate | None, float | None]:
    """EVK4 clock by two routes: its event rate against the DAVIS event rate (mapped to the
    reference by the DAVIS clock, whose drift is known to ``davis_drift_stderr``), and
    against the reference gyro norm. The offset is the first route's (both cameras share the
    contrast-threshold lag); the drift joins both routes' windows (``join_drift``). The first
    route compares ``davis_events`` with ``evk4_view_events`` where given (the events of the
    view both cameras share, ``mmid.sync.views``); the gyro routes take every EVK4 event.

    Returns the event-rate route (the mapping), the gyro route's offset check, the gyro
    route's windows (None without a first offset) and the two routes' offset disagreement
    over the EVK4's span (the loop closure, µs)."""
    step = float(opts["event_bin_us"])
    sig = float(opts["event_smooth_ms"]) * 1000.0
    counts = event_counts(evk4_events, step)
    hp = float(opts["event_highpass_ms"]) * 1000.0
    tf = str(opts["event_transform"])
    shared = counts if evk4_view_events is None else event_counts(evk4_view_events, step)
    b = highpass(smooth(shared, sig), hp, tf)
    a_events = highpass(smooth(event_counts(davis_events, step, davis_clock), sig), hp, tf)
    name_a = "evk4: event rate vs DAVIS event rate"
    min_peak, min_win = float(opts["min_event_peak"]), float(opts["min_event_window_peak"])
    route_a = estimate_clock(a_events, b, name_a, 0.0, opts, min_peak, min_win)
    gap = float(opts["max_imu_gap_ms"]) * 1000.0
    g0, n = grid(ref.t[0], ref.t[-1], step)
    span = None
    if route_a.peak is not None:
        o = route_a.peak.offset_us
        span = (max(ref.t[0], evk4_events.span[0] + o), min(ref.t[-1], evk4_events.span[1] + o))
    # The gyro norm knows nothing of the texture that modulates the event rate; smoothing the
    # rate like the gyro leaves the motion both share. The route is a check on the offset
    # (is it the same lobe?).
    gsig = float(opts["gyro_smooth_ms"]) * 1000.0
    flashes = light_changes(counts, LIGHT_CHANGE_SHORT_MS * 1000.0, LIGHT_CHANGE_LONG_MS * 1000.0,
                            LIGHT_CHANGE_RATIO, LIGHT_CHANGE_PAD_MS * 1000.0)
    left_out = {"light_changes_left_out_us": [[round(a), round(b)] for a, b in flashes]}
    a_gyro = gyro_series(ref.t, ref.gyro, g0, step, n, gap, gsig, span)
    b_gyro = per_stretch_gain(without(smooth(counts, max(gsig, sig)), flashes), flashes)
    route_b = estimate_clock(a_gyro, b_gyro, "evk4: event rate vs gyro |omega|", 0.0, opts,
                             float(opts["min_gyro_event_peak"]), 0.0, windows=False)
    if flashes:
        route_b.evidence.update(left_out)
    route_g = None
    other = None
    if route_a.peak is not None:
        # Its drift, windowed near the first route's offset (the lag range only has to
        # cover the contrast-threshold lag) and without the prior, which is applied once,
        # to the joint drift.
        hpg = GYRO_DRIFT_HIGHPASS_MS * 1000.0
        ga = highpass(gyro_series(ref.t, ref.gyro, g0, step, n, gap, sig, span), hpg,
                      GYRO_DRIFT_TRANSFORM)
        gb = without(highpass(smooth(counts, sig), hpg, GYRO_DRIFT_TRANSFORM), flashes)
        g_opts = {**opts, "lag_range_s": 2.0 * float(opts["window_search_ms"]) / 1000.0,
                  "drift_prior_ppm": 0.0}
        route_g = estimate_clock(ga, gb, "evk4: event rate vs gyro |omega|, windows (drift)",
                                 route_a.peak.offset_us, g_opts,
                                 float(opts["min_gyro_event_peak"]), min_win)
        usable = route_g.fit is not None and all(
            f.check in gate.OFFSET_ONLY for f in route_g.failures)
        route_g.evidence["used_for_drift"] = bool(usable)
        if flashes:
            route_g.evidence.update(left_out)
        if usable:
            other = (route_g.fit.slope, route_g.fit.slope_stderr)
        by_records = None
        if opts["record_time_drift"] and evk4_events.packets is not None:
            by_records = stamps_drift(ref, *evk4_events.packets)
        route_a = estimate_clock(
            a_events, b, name_a, 0.0, opts, min_peak, min_win,
            combine=lambda fit: _join_record_drift(fit, by_records, davis_drift_stderr, other,
                                                   MAX_EVENT_ENVELOPE_RESIDUAL_US))
    loop = None
    if route_a.clock is not None and route_b.clock is not None:
        # Route b's offset holds for the middle of the recording (no drift of its own).
        mid = 0.5 * (evk4_events.span[0] + evk4_events.span[1])
        loop = float(abs(route_a.clock.offset_us + route_a.clock.drift * mid
                         - route_b.clock.offset_us))
    return route_a, route_b, route_g, loop
