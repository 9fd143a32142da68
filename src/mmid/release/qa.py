"""The release's quality page (qa.md): sync confidence, calibration error, valid-depth density.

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
    EVIDENCE,
    EVIDENCE_PEAK,
    METHOD,
    METHOD_REFERENCE,
    OVERRIDE,
)
from mmid.formats.files import atomic_path, read_json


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
    """The evidence's ``confidence``, else its normalised correlation peak height(s).

    mmid.sync records ``peak`` (and, per route, ``*.peak``); the weakest route counts.
    """
    ev = clock.get(EVIDENCE) or {}
    if "confidence" in ev:
        return float(ev["confidence"])
    peaks = [v for k, v in _numbers(ev).items()
             if k == EVIDENCE_PEAK or k.endswith(f".{EVIDENCE_PEAK}")]
    return min(peaks) if peaks else None


def recording_qa(rec_dir: Path, meta: dict, bounds: dict) -> dict:
    """Sync confidence, calibration error and valid-depth density of one recording, flagged."""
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
        elif conf is None:
            flags.append(f"{name}: sync confidence not recorded")
        elif conf < bounds["min_sync_confidence"]:
            flags.append(f"{name}: sync confidence {conf:.3f} < {bounds['min_sync_confidence']}")
    calib_err: dict[str, dict[str, float]] = {}
    cams = calib.get(calibration_result.CAMERAS) or calib
    for cam in meta.get("cameras", []):
        c = cams.get(cam) or {}
        after = {k: v for k, v in _numbers(c.get(calibration_result.AFTER)).items()}
        calib_err[cam] = after
        if c.get(calibration_result.FLAG):
            flags.append(f"{cam}: calibration flagged: {c[calibration_result.FLAG]}")
        for k, v in after.items():
            if k.endswith("_px") and v > bounds["max_calibration_error_px"]:
                flags.append(f"{cam}: calibration {k} = {v:.3f} px > "
                             f"{bounds['max_calibration_error_px']}")
    density: dict[str, float] = {}
    for cam in meta.get("cameras", []):
        p = rec_dir / layout.sample_table(cam)
        vf = arrow.to_numpy(arrow.read_parquet(p, columns=["valid_fraction"]).column(0))
        density[cam] = float(vf.mean()) if vf.size else 0.0
        if density[cam] < bounds["min_valid_density"]:
            flags.append(f"{cam}: valid-depth density {density[cam]:.3f} < "
                         f"{bounds['min_valid_density']}")
    return {"sync_confidence": sync_conf, "calibration_error": calib_err,
            "valid_density": density, "flags": flags}


def qa_markdown(qa: dict[str, dict], bounds: dict, version: str, excluded: list[str]) -> str:
    """qa.md: one row per recording with its figures and flags, then the excluded ones."""
    lines = [f"# Release {version}: quality summary", "",
             f"Bounds: sync confidence >= {bounds['min_sync_confidence']}, calibration error "
             f"<= {bounds['max_calibration_error_px']} px, valid-depth density >= "
             f"{bounds['min_valid_density']}.", "",
             "| recording | sync confidence | calibration error (after) | valid-depth density "
             "| flags |", "|---|---|---|---|---|"]
    for rec in sorted(qa):
        q = qa[rec]
        sc = ", ".join(f"{k} {'n/a' if v is None else f'{v:.3f}'}"
                       for k, v in q["sync_confidence"].items())
        ce = "; ".join(f"{cam}: " + ", ".join(f"{k} {v:.3g}" for k, v in d.items())
                       for cam, d in q["calibration_error"].items())
        vd = ", ".join(f"{k} {v:.3f}" for k, v in q["valid_density"].items())
        fl = "; ".join(q["flags"]) or "ok"
        lines.append(f"| {rec} | {sc} | {ce} | {vd} | {fl} |")
    n_flag = sum(1 for q in qa.values() if q["flags"])
    lines += ["", f"{n_flag} of {len(qa)} recordings flagged."]
    if excluded:
        lines += ["", "Excluded from this release by configuration: " + ", ".join(excluded)]
    return "\n".join(lines) + "\n"


def gather_figures(sources: Iterable[str | Path], targets: Iterable[str | Path]) -> None:
    """Copy each QA figure to its place in the report (each target replaced atomically)."""
    for src, dst in zip(sources, targets, strict=True):
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)
