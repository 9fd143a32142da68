"""A recording's ``meta.json``: its sheet row, clocks, counts, raw digest and export options."""

from __future__ import annotations

from pathlib import Path

from mmid.formats.clock_mapping import DOC_CLOCKS, DRIFT, METHOD, OFFSET_US, OVERRIDE

CLOCK_MAPPING = ("t_ref = offset_us + (1 + drift) * t_sensor; "
                 "t_sensor = (t_ref - offset_us) / (1 + drift)")


def recording_meta(rec_id: str, row: dict, sync_doc: dict, raw: dict, bag: Path | list[Path],
                   counts: dict, opts: dict, cameras: list[str]) -> dict:
    """The recording's metadata: sheet row (no release-wide values), clocks, raw digest."""
    clocks = {}
    for name, c in (sync_doc.get(DOC_CLOCKS) or {}).items():
        clocks[name] = {"offset_us": c.get(OFFSET_US), "drift": c.get(DRIFT),
                        "method": c.get(METHOD), "override": bool(c.get(OVERRIDE, False))}
    overrides = {k: v for k, v in row.items() if k.endswith("_offset_us") and v not in (None, "")}
    return {
        "id": rec_id,
        "row": {k: v for k, v in sorted(row.items()) if k != "split"},
        "environment": row.get("environment"),
        "lighting": row.get("lighting"),
        "session": row.get("rig_session") or rec_id,
        "cameras": list(cameras),
        # a split recording listed file by file: its files' names, as the sheet lists them
        "raw": {"name": ";".join(b.name for b in bag) if isinstance(bag, list) else bag.name,
                "size": raw["size"], "sha256": raw["sha256"]},
        "clocks": clocks,
        "clock_mapping": CLOCK_MAPPING,
        "overrides": overrides,
        "counts": counts,
        "export_options": {k: v for k, v in sorted(opts.items()) if k != "digest_cache"},
    }
