"""The rig session's drift: one drift per sensor clock, fitted across every recording of a rig
session, and each recording's mapping re-made with it.

A recording pins its clocks' offsets in its middle well (the windows' mean) but their drift
only over its own few seconds, and the drift's error grows towards the recording's ends. The
recordings of one rig session are made with the same crystals in one sitting, so they share
the drift to well within what one recording can measure (the crystal's temperature moves it
by tenths of a ppm between bags), while their offsets are their own (a driver restarted
between bags starts its clock anew). So the session's drift is the members' measured drifts
(before the prior, each with its error) pooled by inverse variance; each member keeps the
offset it measured in its middle and takes the pooled drift through it.

Pooling trusts that the members agree: a member whose drift lies more than
``MAX_SESSION_SIGMA`` of the errors from the rest's (a driver that ran another clock, a
recording whose record times were disturbed) is left out of the pool and keeps its own
mapping, and where the kept members scatter beyond their errors the pooled error grows by the
Birge ratio, so the pool never states more than the members show. Manual overrides are left
as they are and pool nothing.

Where the drivers ran through the session (no restart between bags), each sensor has one clock
across it, and the members' middle offsets lie on one line whose slope is the drift
(``continuous_line``, with ``session_clock: auto``): then each member's offset is the line's at
its middle, pinned by every member, and the drift the line's, pinned by minutes between the
members rather than a recording's seconds. Whether they do is tested, never assumed: a member
more than MAX_SESSION_SIGMA from the line through the rest is left out (a driver restarted part
way), and restarted drivers' offsets, hundreds of ms apart, make no line at all.

``pool_session(docs, options)`` is the pure core (sync.json documents in and out);
``run_session_sync(rec, measured, out_json, options)`` the stage run. A session of one
recording is left exactly as measured (the same bytes).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmid.errors import SyncInputError
from mmid.formats.clock_mapping import (
    DOC_CLOCKS,
    DRIFT,
    EVIDENCE,
    EVIDENCE_DRIFT_FIT,
    EVIDENCE_DRIFT_FIT_STDERR,
    EVIDENCE_DRIFT_FROM,
    EVIDENCE_DRIFT_PPM,
    EVIDENCE_DRIFT_STDERR,
    EVIDENCE_ERROR_ENDS,
    EVIDENCE_HALF_SPAN,
    EVIDENCE_OFFSET_MID,
    EVIDENCE_OFFSET_STDERR,
    EVIDENCE_SESSION,
    EVIDENCE_T_MID,
    OFFSET_US,
    OVERRIDE,
    entry_clock,
    read_sync_document,
)
from mmid.formats.files import atomic_path, dumps_json
from mmid.sync.drift import error_anywhere, shrink_drift

log = logging.getLogger(__name__)

# A member whose drift is further than this many standard errors (its own and the rest's
# pooled, combined) from the rest's pooled drift is left out of the pool. The windows' stated
# errors are optimistic by up to ~3x on the synthetic recordings (benchmarks/history/sync.md),
# as for the record-time route (estimators.MAX_RECORD_ROUTE_SIGMA).
MAX_SESSION_SIGMA = 5.0

POOLED_CLOCKS = ("davis", "evk4")
DRIFT_FROM_SESSION = "session"
DRIFT_FROM_LINE = "session, continuous clock"

# The evidence a member's entry must carry to be pooled.
_NEEDED = (EVIDENCE_DRIFT_FIT, EVIDENCE_DRIFT_FIT_STDERR, EVIDENCE_OFFSET_MID, EVIDENCE_T_MID,
           EVIDENCE_OFFSET_STDERR, EVIDENCE_HALF_SPAN)


@dataclass(frozen=True)
class Member:
    """One recording's measurement of a clock, as its sync.json states it (µs, 1 / µs)."""

    rec: str
    drift: float  # before the prior
    stderr: float
    offset_mid_us: float
    t_mid_us: float  # sensor clock
    offset_stderr_us: float
    half_span_us: float


@dataclass(frozen=True)
class Pool:
    """The session's drift of one clock: the members pooled and those left out (rec -> how
    many sigma from the rest, or None: no stated error to weigh it by)."""

    drift: float  # after the prior
    stderr: float  # after the prior
    measured: float  # before the prior
    measured_stderr: float
    birge_ratio: float
    pooled: tuple[str, ...]
    left_out: dict[str, float | None]


def _weighted(members: list[Member]) -> tuple[float, float, float]:
    """Inverse-variance mean, its error, and the Birge ratio of the members about it."""
    d = np.array([m.drift for m in members])
    w = 1.0 / np.array([m.stderr for m in members]) ** 2
    mean = float(np.sum(w * d) / np.sum(w))
    se = float(1.0 / np.sqrt(np.sum(w)))
    birge = float(np.sqrt(np.sum(w * (d - mean) ** 2) / (len(d) - 1))) if len(d) > 1 else 1.0
    return mean, se, birge


def _sigma_from_rest(members: list[Member], i: int) -> float:
    rest = members[:i] + members[i + 1:]
    mean, se, _ = _weighted(rest)
    return abs(members[i].drift - mean) / float(np.hypot(members[i].stderr, se))


def _weighable(m: Member) -> bool:
    return bool(np.isfinite(m.stderr) and m.stderr > 0)


def _leave_out(keep: list[Member], sigma: Callable[[list[Member], int], float]
               ) -> tuple[list[Member] | None, dict[str, float]]:
    """``keep`` less its members beyond MAX_SESSION_SIGMA of the rest (``sigma(members, i)``),
    left out one at a time, the furthest first, while three or more remain; and those left
    out (rec -> sigma). None instead of the members where fewer than two agree."""
    keep = list(keep)
    left: dict[str, float] = {}
    while len(keep) >= 3:
        z = [sigma(keep, i) for i in range(len(keep))]
        worst = int(np.argmax(z))
        if z[worst] <= MAX_SESSION_SIGMA:
            break
        left[keep[worst].rec] = round(float(z[worst]), 3)
        keep.pop(worst)
    if len(keep) < 2 or (len(keep) == 2 and sigma(keep, 0) > MAX_SESSION_SIGMA):
        return None, left
    return keep, left


def pool_drift(members: list[Member], prior: float) -> Pool | None:
    """The members' drifts pooled (``prior``: the drift prior's std, 1 / µs). Members are left
    out one at a time, the furthest first, while one lies beyond MAX_SESSION_SIGMA of the rest
    and three or more remain; two that disagree so are not pooled (None), nor is one."""
    keep = [m for m in members if _weighable(m)]
    # None: a drift without a usable stated error, which cannot be weighed
    left: dict[str, float | None] = {m.rec: None for m in members if m not in keep}
    kept, far = _leave_out(keep, _sigma_from_rest)
    left.update(far)
    if kept is None:
        return None
    mean, se, birge = _weighted(kept)
    se *= max(1.0, birge)
    drift, post = shrink_drift(mean, se, prior)
    return Pool(drift, post, mean, se, birge, tuple(m.rec for m in kept), left)


@dataclass(frozen=True)
class Line:
    """One clock through a session whose drivers ran throughout: ``offset(t) = c0 + drift *
    (t - t0)`` (sensor µs), its covariance (of c0 and drift), the members on it and those
    left out (rec -> sigma)."""

    t0: float
    c0: float
    drift: float
    cov: np.ndarray
    birge_ratio: float
    members: tuple[str, ...]
    left_out: dict[str, float]

    def offset_at(self, t: float) -> float:
        return self.c0 + self.drift * (t - self.t0)

    @property
    def drift_stderr(self) -> float:
        return float(np.sqrt(self.cov[1, 1]))

    def stderr_at(self, t: float) -> float:
        v = np.array([1.0, t - self.t0])
        return float(np.sqrt(v @ self.cov @ v))


def _line(members: list[Member], drift: float, drift_se: float, inflate: bool = True) -> Line:
    """The weighted straight line through the members' middle offsets, with the pooled drift
    as one more observation of its slope; with ``inflate``, its errors grown by the Birge
    ratio (a test of a member against the rest must not: members that disagree among
    themselves would widen the rest's line until anything fits it)."""
    t = np.array([m.t_mid_us for m in members])
    y = np.array([m.offset_mid_us for m in members])
    se = np.array([m.offset_stderr_us for m in members])
    w = 1.0 / se ** 2
    t0 = float(np.sum(w * t) / np.sum(w))
    a = np.vstack([np.stack([1.0 / se, (t - t0) / se], axis=1), [[0.0, 1.0 / drift_se]]])
    b = np.concatenate([y / se, [drift / drift_se]])
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    cov = np.linalg.inv(a.T @ a)
    dof = a.shape[0] - 2
    birge = float(np.sqrt(np.sum((a @ coef - b) ** 2) / dof)) if dof > 0 else 1.0
    if inflate:
        cov = cov * max(1.0, birge) ** 2
    return Line(t0, float(coef[0]), float(coef[1]), cov, birge,
                tuple(m.rec for m in members), {})


def _sigma_from_line(members: list[Member], i: int, drift: float, drift_se: float) -> float:
    rest = _line(members[:i] + members[i + 1:], drift, drift_se, inflate=False)
    m = members[i]
    return abs(m.offset_mid_us - rest.offset_at(m.t_mid_us)) / float(
        np.hypot(m.offset_stderr_us, rest.stderr_at(m.t_mid_us)))


def continuous_line(members: list[Member], pool: Pool) -> Line | None:
    """The members' clock as one line through their middle offsets, where they lie on one:
    the drivers ran through the session, so the offset at each member's middle is the
    line's, pinned by all of them, and the drift by their spread in time. Members are left
    out one at a time, the furthest first, while one lies beyond MAX_SESSION_SIGMA of the
    line through the rest and three or more remain; fewer than two on a line: None (each
    driver restarted: offsets of their own)."""
    keep = [m for m in members if m.rec in pool.pooled and m.offset_stderr_us > 0]
    kept, left = _leave_out(keep, lambda ms, i: _sigma_from_line(ms, i, pool.drift,
                                                                 pool.stderr))
    if kept is None:
        return None
    return dataclasses.replace(_line(kept, pool.drift, pool.stderr), left_out=left)


def _member(rec: str, entry: dict, source: str) -> Member:
    ev = entry.get(EVIDENCE) or {}
    missing = [k for k in _NEEDED if k not in ev]
    if missing:
        raise SyncInputError(f"{source}: evidence lacks {missing}, which the rig session's "
                             "drift is pooled from (a sync.json from an older mmid: rerun "
                             "the recording's sync)")
    bad = [k for k in _NEEDED if isinstance(ev[k], bool) or not isinstance(ev[k], (int, float))
           or not np.isfinite(ev[k])]
    if bad:
        raise SyncInputError(f"{source}: evidence {bad} must be finite numbers, not "
                             f"{[ev[k] for k in bad]}")
    return Member(rec, float(ev[EVIDENCE_DRIFT_FIT]) * 1e-6,
                  float(ev[EVIDENCE_DRIFT_FIT_STDERR]) * 1e-6, float(ev[EVIDENCE_OFFSET_MID]),
                  float(ev[EVIDENCE_T_MID]), float(ev[EVIDENCE_OFFSET_STDERR]),
                  float(ev[EVIDENCE_HALF_SPAN]))


def _remapped(entry: dict, m: Member, pool: Pool, shift_us: float, line: Line | None) -> dict:
    """``entry`` with the pooled drift through its own middle offset (``m``'s, already moved by
    ``shift_us``), or on ``line`` where it lies on the session's continuous clock."""
    out = copy.deepcopy(entry)
    ev = out[EVIDENCE]
    own = {OFFSET_US: entry[OFFSET_US], EVIDENCE_DRIFT_PPM: ev.get(EVIDENCE_DRIFT_PPM),
           EVIDENCE_DRIFT_STDERR: ev.get(EVIDENCE_DRIFT_STDERR),
           EVIDENCE_OFFSET_MID: ev.get(EVIDENCE_OFFSET_MID),
           EVIDENCE_ERROR_ENDS: ev.get(EVIDENCE_ERROR_ENDS)}
    t = m.t_mid_us
    if line is not None and m.rec in line.members:
        drift, drift_se, c0 = line.drift, line.drift_stderr, line.offset_at(t)
        offset_se = line.stderr_at(t)
        err = max(line.stderr_at(t - m.half_span_us), line.stderr_at(t + m.half_span_us))
        how = DRIFT_FROM_LINE
    else:
        drift, drift_se, c0 = pool.drift, pool.stderr, m.offset_mid_us
        offset_se = m.offset_stderr_us
        err = error_anywhere(offset_se, drift_se, m.half_span_us)
        how = DRIFT_FROM_SESSION
    out[OFFSET_US] = round(c0 - drift * t, 3)
    out[DRIFT] = round(drift, 12)
    ev.update({EVIDENCE_DRIFT_PPM: round(drift * 1e6, 4),
               EVIDENCE_DRIFT_STDERR: round(drift_se * 1e6, 4),
               EVIDENCE_DRIFT_FROM: how, EVIDENCE_OFFSET_MID: round(c0, 2),
               EVIDENCE_OFFSET_STDERR: round(offset_se, 2),
               EVIDENCE_ERROR_ENDS: round(err, 2)})
    ev[EVIDENCE_SESSION] = {"used": True, **_pool_doc(pool), "own": own,
                            "offset_shift_us": round(shift_us, 3),
                            "continuous_clock": _line_doc(line, m.rec)}
    return out


def _kept(entry: dict, shift_us: float, note: dict) -> dict:
    """``entry`` as measured, with the session's ``note`` and, where the DAVIS mapping it was
    measured against moved by ``shift_us`` at its middle, its offset moved with it."""
    out = copy.deepcopy(entry)
    ev = out[EVIDENCE]
    if shift_us != 0.0:
        out[OFFSET_US] = round(float(entry[OFFSET_US]) + shift_us, 3)
        ev[EVIDENCE_OFFSET_MID] = round(float(ev[EVIDENCE_OFFSET_MID]) + shift_us, 2)
        note = {**note, "offset_shift_us": round(shift_us, 3)}
    ev[EVIDENCE_SESSION] = note
    return out


def _line_doc(line: Line | None, rec: str) -> dict:
    if line is None:
        return {"used": False}
    return {"used": rec in line.members, "members": list(line.members),
            "drift_ppm": round(line.drift * 1e6, 4),
            "drift_stderr_ppm": round(line.drift_stderr * 1e6, 4),
            "birge_ratio": round(line.birge_ratio, 3),
            "left_out_sigma": dict(sorted(line.left_out.items()))}


def _pool_doc(pool: Pool) -> dict:
    return {"pooled": list(pool.pooled),
            "drift_ppm": round(pool.drift * 1e6, 4),
            "drift_stderr_ppm": round(pool.stderr * 1e6, 4),
            "measured_ppm": round(pool.measured * 1e6, 4),
            "measured_stderr_ppm": round(pool.measured_stderr * 1e6, 4),
            "birge_ratio": round(pool.birge_ratio, 3),
            "left_out_sigma": dict(sorted(pool.left_out.items()))}


def _evk4_shift(measured: dict, final: dict, evk4: dict) -> float:
    """How far the DAVIS mapping's change (``measured`` to ``final``, two sync.json
    documents) moves DAVIS events at the EVK4's middle (µs)."""
    old = (measured.get(DOC_CLOCKS) or {}).get("davis")
    new = (final.get(DOC_CLOCKS) or {}).get("davis")
    ev = evk4.get(EVIDENCE) or {}
    if old is None or new is None or EVIDENCE_T_MID not in ev:
        return 0.0
    t_ref = float(ev[EVIDENCE_OFFSET_MID]) + float(ev[EVIDENCE_T_MID])
    a, b = entry_clock(old), entry_clock(new)
    t_davis = (t_ref - a.offset_us) / (1.0 + a.drift)
    return (b.offset_us + (1.0 + b.drift) * t_davis) - t_ref


def pool_session(docs: Mapping[str, dict], options: dict,
                 sources: Mapping[str, str] | None = None) -> dict[str, dict]:
    """Every member's sync.json document with its DAVIS and EVK4 drift the session's.

    ``docs``: recording -> its own sync.json document (as ``mmid.sync.run_sync`` wrote it);
    ``options``: the config section ``sync`` (``session_drift``: ``pooled`` or ``own``,
    ``drift_prior_ppm``); ``sources`` names each document's file for errors. A session of one
    recording, or ``session_drift: own``, returns the documents as they are.
    """
    out = {rec: copy.deepcopy(doc) for rec, doc in docs.items()}
    if len(docs) < 2 or options.get("session_drift", "pooled") == "own":
        return out
    sources = sources or {rec: f"recording {rec!r}" for rec in docs}
    prior = float(options["drift_prior_ppm"]) * 1e-6
    for name in POOLED_CLOCKS:
        members, entries = [], {}
        for rec in sorted(docs):
            entry = (docs[rec].get(DOC_CLOCKS) or {}).get(name)
            if entry is None or entry.get(OVERRIDE) or EVIDENCE not in entry:
                continue
            entries[rec] = entry
            members.append(_member(rec, entry, f"{sources[rec]}: clocks.{name}"))
        # The EVK4's middles move with the DAVIS mapping its event-rate route compared with
        # (the DAVIS's entries are final by now).
        shifts = {m.rec: _evk4_shift(docs[m.rec], out[m.rec], entries[m.rec])
                  if name == "evk4" else 0.0 for m in members}
        members = [dataclasses.replace(m, offset_mid_us=m.offset_mid_us + shifts[m.rec])
                   for m in members]
        pool = pool_drift(members, prior)
        line = (continuous_line(members, pool) if pool is not None
                and options.get("session_clock", "auto") == "auto" else None)
        for m in members:
            if pool is None or m.rec not in pool.pooled:
                note: dict = {"used": False, "measured_by": [x.rec for x in members]}
                if pool is not None:
                    z = pool.left_out[m.rec]
                    note.update({"why": "no stated error of its drift" if z is None
                                 else f"{z} sigma from the others", **_pool_doc(pool)})
                elif sum(1 for x in members if _weighable(x)) < 2:
                    note["why"] = "fewer than two recordings measured it with a stated error"
                else:
                    note["why"] = f"two recordings that disagree beyond {MAX_SESSION_SIGMA} sigma"
                out[m.rec][DOC_CLOCKS][name] = _kept(entries[m.rec], shifts[m.rec], note)
                continue
            out[m.rec][DOC_CLOCKS][name] = _remapped(entries[m.rec], m, pool, shifts[m.rec],
                                                     line)
    return out


def run_session_sync(rec: str, measured: Mapping[str, Path], out_json: Path,
                     options: dict) -> dict:
    """Write ``rec``'s sync.json (``out_json``) with its rig session's drift.

    ``measured``: every recording of the session -> its own sync.json as the sync stage
    measured it (``rec`` among them). Returns the document written.
    """
    if rec not in measured:
        raise SyncInputError(f"recording {rec!r}: not among its rig session's recordings "
                             f"{sorted(measured)}")
    docs = {r: read_sync_document(p) for r, p in measured.items()}
    doc = pool_session(docs, options, {r: str(p) for r, p in measured.items()})[rec]
    with atomic_path(Path(out_json)) as tmp:
        tmp.write_text(dumps_json(doc))
    for name in POOLED_CLOCKS:
        sess = ((doc.get(DOC_CLOCKS) or {}).get(name, {}).get(EVIDENCE) or {}).get(
            EVIDENCE_SESSION)
        if sess is None:
            continue
        if sess["used"]:
            ev = doc[DOC_CLOCKS][name][EVIDENCE]
            log.info("sync %s: %s: the rig session's drift %.4f ppm (+/- %.4f; %s) of %d "
                     "recordings", rec, name, ev[EVIDENCE_DRIFT_PPM], ev[EVIDENCE_DRIFT_STDERR],
                     ev[EVIDENCE_DRIFT_FROM], len(sess["pooled"]))
        else:
            log.warning("sync %s: %s keeps its own drift: %s", rec, name, sess["why"])
    return doc
