"""The release's quality page (qa.md): each recording judged against the bounds the truth is
held to where there is one (clock error anywhere in the recording, residual misalignment in
pixels), with figures that measure the recording rather than its scene: the clock mapping
against its own evidence and stated uncertainty, the shift of the depth edges onto the event
edges in the released samples (``mmid.release.alignment``), the valid-depth density.

Also the other stages' QA figures, gathered for ``snakemake --report``.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable
from pathlib import Path

from mmid.formats import arrow, calibration_result
from mmid.formats import release_layout as layout
from mmid.formats.clock_mapping import (
    DOC_CLOCKS,
    DRIFT,
    EVIDENCE,
    EVIDENCE_DRIFT_PPM,
    EVIDENCE_ERROR_ENDS,
    EVIDENCE_OFFSET_MID,
    EVIDENCE_PEAK,
    EVIDENCE_SESSION,
    EVIDENCE_T_MID,
    EVIDENCE_WINDOW_US,
    EVIDENCE_WINDOWS,
    METHOD,
    METHOD_REFERENCE,
    OFFSET_US,
    OVERRIDE,
)
from mmid.formats.files import atomic_path, read_json
from mmid.release.alignment import Alignment, measure_alignment


def _numbers(d: object, prefix: str = "") -> dict[str, float]:
    """Flatten the numeric leaves of a nested dict: ``{"a.b": 1.0}``."""
    out: dict[str, float] = {}
    if isinstance(d, dict):
        for k, v in sorted(d.items()):
            out.update(_numbers(v, f"{prefix}{k}."))
    elif isinstance(d, int | float) and not isinstance(d, bool):
        out[prefix.rstrip(".")] = float(d)
    return out


def _sync_confidence(clock: dict) -> float | None:
    """The evidence's ``confidence``, else the normalised correlation peak height of the route
    the mapping comes from (``peak``); without one, the weakest route's (``*.peak``).

    The EVK4's other routes are a check of the offset (gated by the loop closure) and a drift
    measurement weighed by its own error: sync judges them. Their peaks drop where the robot
    stands still much of the time (a teleoperated row: 0.47 with the clock 0.4 ms off, well
    within the bound), so the weakest of them says nothing of the mapping.
    """
    ev = clock.get(EVIDENCE) or {}
    if "confidence" in ev:
        return float(ev["confidence"])
    numbers = _numbers(ev)
    if EVIDENCE_PEAK in numbers:
        return numbers[EVIDENCE_PEAK]
    peaks = [v for k, v in numbers.items() if k.endswith(f".{EVIDENCE_PEAK}")]
    return min(peaks) if peaks else None


def _clock_checks(name: str, c: dict, bound_us: float | None) -> list[str]:
    """A mapping against the line its evidence describes, and its stated uncertainty at the
    recording's ends, both against the clock's bound (µs anywhere in the recording).

    The line's offset in the middle and its drift are what the windows measured; a mapping
    that departs from them by more than the bound at the ends of the windows' span was not
    made from that evidence (a hand-edited or wrongly applied clock). A mapping whose stated
    1-sigma uncertainty at the ends is more than half the bound cannot be shown to be inside
    it. Evidence without these figures (an older sync.json) is not judged on them.
    """
    ev = c.get(EVIDENCE) or {}
    out: list[str] = []
    if bound_us is None:
        return out
    need = (EVIDENCE_OFFSET_MID, EVIDENCE_T_MID, EVIDENCE_DRIFT_PPM, EVIDENCE_WINDOW_US,
            EVIDENCE_WINDOWS)
    if all(isinstance(ev.get(k), int | float) for k in need):
        t_mid = float(ev[EVIDENCE_T_MID])
        half = 0.5 * float(ev[EVIDENCE_WINDOW_US]) * float(ev[EVIDENCE_WINDOWS])
        mid = float(c[OFFSET_US]) + float(c[DRIFT]) * t_mid - float(ev[EVIDENCE_OFFSET_MID])
        slope = float(c[DRIFT]) - float(ev[EVIDENCE_DRIFT_PPM]) * 1e-6
        apart = abs(mid) + abs(slope) * half
        if apart > bound_us:
            out.append(f"{name}: clock mapping {apart:.0f} us from the line its evidence "
                       f"measured (> {bound_us:g} us)")
    err = ev.get(EVIDENCE_ERROR_ENDS)
    if isinstance(err, int | float) and 2.0 * float(err) > bound_us:
        out.append(f"{name}: stated clock uncertainty at the recording's ends 2 x {err:.0f} us "
                   f"> {bound_us:g} us")
    return out


def recording_qa(rec_dir: Path, meta: dict, bounds: dict) -> dict:
    """Sync confidence, calibration figures, the residual misalignment measured in the
    samples and valid-depth density of one recording, flagged against ``bounds``."""
    flags: list[str] = []
    sync = read_json(rec_dir / layout.SYNC)
    calib = read_json(rec_dir / layout.CALIBRATION)
    sync_conf: dict[str, float | None] = {}
    for name, c in sorted((sync.get(DOC_CLOCKS) or {}).items()):
        if c.get(METHOD) == METHOD_REFERENCE:
            continue
        conf = _sync_confidence(c)
        sync_conf[name] = None if conf is None else float(conf)
        if c.get(OVERRIDE):
            flags.append(f"{name}: manual clock override")
            continue
        if conf is None:
            flags.append(f"{name}: sync confidence not recorded")
        elif conf < bounds["min_sync_confidence"]:
            flags.append(f"{name}: sync confidence {conf:.3f} < {bounds['min_sync_confidence']}")
        flags += _clock_checks(name, c, bounds["max_clock_error_us"].get(name))
    calib_err: dict[str, dict[str, float]] = {}
    residual: dict[str, Alignment | None] = {}
    cams = calib.get(calibration_result.CAMERAS) or calib
    for cam in meta.get("cameras", []):
        c = cams.get(cam) or {}
        calib_err[cam] = dict(_numbers(c.get(calibration_result.AFTER)))
        if c.get(calibration_result.FLAG):
            flags.append(f"{cam}: calibration flagged: {c[calibration_result.FLAG]}")
        # The calibration's own figures (edge distance, alignment score) depend on the
        # scene as much as on the alignment, so they are shown, not judged; the residual
        # measured in the samples is judged (mmid.release.alignment).
        a = residual[cam] = measure_alignment(rec_dir, cam)
        bound = bounds["max_alignment_px"].get(cam)
        if a is not None and a.residual_px is not None and bound is not None \
                and a.residual_px > bound:
            flags.append(f"{cam}: depth edges {a.residual_px:.2f} px from the event edges "
                         f"(shift {a.shift[0]:+.2f}, {a.shift[1]:+.2f} px) > {bound:g} px")
    density: dict[str, float] = {}
    for cam in meta.get("cameras", []):
        p = rec_dir / layout.sample_table(cam)
        vf = arrow.to_numpy(arrow.read_parquet(p, columns=["valid_fraction"]).column(0))
        density[cam] = float(vf.mean()) if vf.size else 0.0
        if density[cam] < bounds["min_valid_density"]:
            flags.append(f"{cam}: valid-depth density {density[cam]:.3f} < "
                         f"{bounds['min_valid_density']}")
    session = {name: (c.get(EVIDENCE) or {})[EVIDENCE_SESSION]
               for name, c in sorted((sync.get(DOC_CLOCKS) or {}).items())
               if EVIDENCE_SESSION in (c.get(EVIDENCE) or {})}
    return {"session": meta.get("session"), "session_drift": session,
            "sync_confidence": sync_conf, "calibration_error": calib_err,
            "alignment_px": {cam: None if a is None else a.residual_px
                             for cam, a in residual.items()},
            "alignment_unmeasured": {cam: [] if a is None else list(a.unmeasured)
                                     for cam, a in residual.items()},
            "valid_density": density, "flags": flags}


def _only(unmeasured: list[str]) -> str:
    """Which axis a residual stands for when the scene measures only one."""
    return "" if not unmeasured else f" ({'y' if unmeasured == ['x'] else 'x'} only)"


def _unmeasured(axes: list[str] | None) -> str:
    """Why a camera has no residual: too few edges in its samples for either axis, or none."""
    return "n/a (the scene pins neither axis)" if axes else "n/a"


def _bounds_text(d: dict, unit: str) -> str:
    return ", ".join(f"{k} {v:g} {unit}" for k, v in sorted(d.items()))


def _session_cell(d: dict) -> str:
    """One clock of a rig session as its recordings' sync.json state it."""
    if not d.get("used"):
        return f"own drift ({d.get('why', 'not pooled')})"
    line = d.get("continuous_clock") or {}
    left = sorted({**(d.get("left_out_sigma") or {}), **(line.get("left_out_sigma") or {})})
    if line.get("used"):
        text = (f"{line['drift_ppm']:+.3f} +/- {line['drift_stderr_ppm']:.3f} ppm, one clock "
                f"through {len(line['members'])} of them")
    else:
        text = (f"{d['drift_ppm']:+.3f} +/- {d['drift_stderr_ppm']:.3f} ppm of "
                f"{len(d['pooled'])}, offsets their own")
    return text + (f"; left out: {', '.join(left)}" if left else "")


def _sessions_section(qa: dict[str, dict]) -> list[str]:
    """The rig sessions of more than one recording: each clock's drift across the session,
    whether their offsets lie on one clock, and who was left out, from the sync.json files."""
    members: dict[str, list[str]] = {}
    for rec in sorted(qa):
        if qa[rec].get("session"):
            members.setdefault(qa[rec]["session"], []).append(rec)
    shared = {s: recs for s, recs in sorted(members.items()) if len(recs) > 1}
    if not shared:
        return []
    lines = ["", "Rig sessions (one mounting, one drift per sensor clock; sync.json's "
             "session_drift):", "", "| session | recordings | clock | session drift |",
             "|---|---|---|---|"]
    for session, recs in shared.items():
        clocks = sorted({c for r in recs for c in qa[r].get("session_drift", {})})
        for clock in clocks:
            cells = sorted({_session_cell(qa[r]["session_drift"][clock]) for r in recs
                            if clock in qa[r].get("session_drift", {})})
            lines.append(f"| {session} | {', '.join(recs)} | {clock} | {'; '.join(cells)} |")
    return lines


def qa_markdown(qa: dict[str, dict], bounds: dict, version: str, excluded: list[str]) -> str:
    """qa.md: one row per recording with its figures and flags, then the excluded ones."""
    lines = [f"# Release {version}: quality summary", "",
             f"Bounds: sync confidence >= {bounds['min_sync_confidence']}; clock error anywhere "
             f"in a recording ({_bounds_text(bounds['max_clock_error_us'], 'us')}): the mapping "
             "within it of its evidence's line, twice its stated uncertainty within it; "
             f"residual misalignment ({_bounds_text(bounds['max_alignment_px'], 'px')}): the "
             "shift of the reprojected depth edges onto the event edges in the samples; "
             f"valid-depth density >= {bounds['min_valid_density']}. The calibration's own "
             "figures are shown, not judged (they depend on the scene).", "",
             "| recording | sync confidence | calibration (after) | residual misalignment (px) "
             "| valid-depth density | flags |", "|---|---|---|---|---|---|"]
    for rec in sorted(qa):
        q = qa[rec]
        sc = ", ".join(f"{k} {'n/a' if v is None else f'{v:.3f}'}"
                       for k, v in q["sync_confidence"].items())
        ce = "; ".join(f"{cam}: " + ", ".join(f"{k} {v:.3g}" for k, v in d.items())
                       for cam, d in q["calibration_error"].items())
        al = ", ".join(f"{k} {_unmeasured(q['alignment_unmeasured'].get(k)) if v is None else f'{v:.2f}'}"
                       + _only(q["alignment_unmeasured"][k] if v is not None else [])
                       for k, v in q["alignment_px"].items())
        vd = ", ".join(f"{k} {v:.3f}" for k, v in q["valid_density"].items())
        fl = "; ".join(q["flags"]) or "ok"
        lines.append(f"| {rec} | {sc} | {ce} | {al} | {vd} | {fl} |")
    n_flag = sum(1 for q in qa.values() if q["flags"])
    lines += ["", f"{n_flag} of {len(qa)} recordings flagged."]
    lines += _sessions_section(qa)
    if excluded:
        lines += ["", "Excluded from this release by configuration: " + ", ".join(excluded)]
    return "\n".join(lines) + "\n"


def gather_figures(sources: Iterable[str | Path], targets: Iterable[str | Path]) -> None:
    """Copy each QA figure to its place in the report (each target replaced atomically)."""
    for src, dst in zip(sources, targets, strict=True):
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)
