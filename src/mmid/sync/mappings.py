"""All clock mappings of one recording: the sync.json document, the estimates behind it and
the gate's failures that no manual offset from the sequence sheet covers."""

from __future__ import annotations

from dataclasses import dataclass

from mmid.errors import SyncInputError
from mmid.formats.clock_mapping import (
    DRIFT,
    DRIFT_FROM_WINDOWS,
    DRIFT_NONE,
    METHOD_EVENT_RATE,
    METHOD_GYRO,
    OFFSET_US,
    REFERENCE,
    ClockMap,
    clock_entry,
    overridden_entry,
    reference_entry,
    sync_document,
)
from mmid.sync import gate
from mmid.sync.estimators import Estimate, estimate_davis, estimate_evk4
from mmid.sync.gate import GateFailure
from mmid.sync.inputs import EventStream, Imu
from mmid.sync.options import DEFAULT_OPTIONS, MANUAL_COLUMNS


def _override(entry: dict, est: Estimate | None, failures: list[GateFailure], manual_us: float,
              column: str, span: tuple[float, float] | None) -> dict:
    """A manual offset from the sequence sheet replaces the estimate. The drift is kept
    when the windows gave one that holds; the manual value is then the offset in the middle
    of the recording (without drift the two readings coincide)."""
    drift = 0.0
    held = est is not None and est.fit is not None and not gate.any_of(failures,
                                                                       gate.DRIFT_UNSOUND)
    if held:
        drift = est.fit.slope
    t_mid = 0.0 if span is None else 0.5 * (span[0] + span[1])
    clock = ClockMap(float(manual_us) - drift * t_mid if held else float(manual_us), drift)
    reason = f"manual offset {column}={manual_us} from the sequence sheet"
    if failures:
        reason += "; the estimate had: " + gate.render(failures, "; ")
    return overridden_entry(entry, clock, est.clock if est is not None else None, reason,
                            DRIFT_FROM_WINDOWS if held else DRIFT_NONE)


def _manual_value(name: str, value: object) -> float | None:
    """A manual offset as the sequence sheet gives it: a number, or empty/None (estimate)."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SyncInputError(f"manual {name} offset {value!r} is not a number of "
                             "microseconds") from None


@dataclass
class SyncResult:
    doc: dict
    estimates: list[Estimate]
    failures: list[GateFailure]


def synchronize(ref: Imu, davis: Imu | None, davis_events: EventStream | None,
                evk4_events: EventStream | None, options: dict,
                manual: dict | None = None, evk4_view_events: EventStream | None = None,
                view: dict | None = None) -> SyncResult:
    """All clock mappings of a recording: the sync.json document, the estimates behind it and
    the failures that no manual offset covers (empty: the document is good).

    With ``evk4_view_events`` the EVK4's event-rate route compares ``davis_events`` with it:
    both then the events of the view the two cameras share (``mmid.sync.views``), which
    ``view`` describes in the EVK4's evidence."""
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    manual = {name: _manual_value(name, (manual or {}).get(name)) for name in MANUAL_COLUMNS}
    clocks: dict = {REFERENCE: reference_entry()}
    estimates: list[Estimate] = []
    failures: list[GateFailure] = []

    m_davis = manual.get("davis")
    est_d = None
    if davis is not None:
        est_d = estimate_davis(ref, davis, opts)
        estimates.append(est_d)
    elif m_davis is None:
        failures.append(gate.no_davis_imu())
    clock_d = est_d.clock if est_d is not None else None
    entry = clock_entry(clock_d or ClockMap.identity(), METHOD_GYRO,
                        est_d.evidence if est_d is not None else {})
    if m_davis is not None:
        span = (float(davis.t[0]), float(davis.t[-1])) if davis is not None else None
        entry = _override(entry, est_d, est_d.failures if est_d is not None else [], m_davis,
                          MANUAL_COLUMNS["davis"], span)
        clock_d = ClockMap(entry[OFFSET_US], entry[DRIFT])
    elif est_d is not None and est_d.failures:
        failures += [f.of("davis", est_d.name) for f in est_d.failures]
    clocks["davis"] = entry

    if evk4_events is not None and evk4_events.count:
        m_evk4 = manual.get("evk4")
        est_a = est_b = est_g = None
        loop = None
        if davis_events is None or not davis_events.count:
            if m_evk4 is None:
                failures.append(gate.no_davis_events())
        else:
            # Without a DAVIS mapping (it failed) the routes are still run for the figure.
            dav = clock_d or (ClockMap(est_d.peak.offset_us, 0.0)
                              if est_d is not None and est_d.peak is not None
                              else ClockMap.identity())
            # The DAVIS drift's uncertainty passes on to the EVK4's event-rate route; a
            # manual offset without a drift leaves only the prior's.
            dav_se = float(opts["drift_prior_ppm"]) * 1e-6
            if est_d is not None and clock_d is not None and clock_d.drift != 0.0:
                dav_se = float(est_d.evidence.get("drift_stderr_ppm", dav_se * 1e6)) * 1e-6
            est_a, est_b, est_g, loop = estimate_evk4(ref, davis_events, evk4_events, dav,
                                                      opts, dav_se, evk4_view_events)
            estimates += [est_a, est_b] + ([est_g] if est_g is not None else [])
        ev: dict = {} if est_a is None else dict(est_a.evidence)
        if est_g is not None:
            ev["gyro_drift_route"] = {k: est_g.evidence[k] for k in (
                "peak", "peak_offset_us", "windows_total", "windows_used", "windows_inliers",
                "drift_fit_ppm", "drift_fit_stderr_ppm", "used_for_drift")
                if k in est_g.evidence}
        if est_b is not None:
            ev["gyro_route"] = dict(est_b.evidence)
            if est_b.clock is not None:
                ev["gyro_route"].update(offset_us=round(est_b.clock.offset_us, 3),
                                        drift=round(est_b.clock.drift, 12))
        ev["loop_closure_us"] = None if loop is None else round(loop, 1)
        if view is not None:
            ev["event_rate_view"] = view
        own = [] if est_a is None else [f.of("evk4", est_a.name) for f in est_a.failures]
        if est_b is not None:
            own += [f.of("evk4", est_b.name) for f in est_b.failures]
        disagree = gate.loop_closure(loop, opts)
        if disagree is not None:
            own.append(disagree)
        entry = clock_entry(est_a.clock if est_a is not None and est_a.clock is not None
                            else ClockMap.identity(), METHOD_EVENT_RATE, ev)
        if m_evk4 is not None:
            entry = _override(entry, est_a, own, m_evk4, MANUAL_COLUMNS["evk4"],
                              evk4_events.span)
        else:
            failures += own
        clocks["evk4"] = entry
    return SyncResult(sync_document(clocks), estimates, failures)
