"""The stage run: one recording's ingest directory to its clocks measured alone
(sync_measured.json) and its QA figure."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from mmid.errors import SyncEvidenceWeak, SyncInputError
from mmid.formats.clock_mapping import DOC_CLOCKS, DRIFT, OFFSET_US, OVERRIDE
from mmid.formats.files import atomic_path, dumps_json, read_json
from mmid.formats.ingest_layout import IngestLayout
from mmid.rig import Rig, load_rig
from mmid.sync.figure import plot_sync
from mmid.sync.gate import render
from mmid.sync.inputs import EventStream, read_imu
from mmid.sync.mappings import SyncResult, synchronize
from mmid.sync.views import EVENT_CAMERAS, shared_views

log = logging.getLogger(__name__)


def _failed_figure(figure: Path) -> Path:
    return figure.with_name(figure.stem + ".failed" + figure.suffix)


def _views(layout: IngestLayout, rig: Rig | Path | None, options: dict
           ) -> tuple[dict[str, np.ndarray] | None, dict]:
    """The shared view of the two event cameras at their recorded sizes, and how the EVK4's
    evidence describes it: None (every event) without a rig, with ``event_rate_view: whole``,
    or without both cameras' events."""
    if options.get("event_rate_view", "shared") == "whole":
        return None, {"mode": "whole"}
    if rig is None:
        return None, {"mode": "whole", "why": "no rig given"}
    metas = {cam: layout.event_meta(cam) for cam in EVENT_CAMERAS}
    if not all(m.exists() for m in metas.values()):
        return None, {"mode": "whole", "why": "no event metadata"}
    sizes = {}
    for cam, m in metas.items():
        meta = read_json(m)
        sizes[cam] = (int(meta["width"]), int(meta["height"]))
    views = shared_views(rig if isinstance(rig, Rig) else load_rig(rig), sizes)
    return views, {"mode": "shared", "pixels_shared": {
        cam: round(float(v.mean()), 4) for cam, v in views.items()}}


def run_sync(ingest_dir: Path, out_json: Path, figure: Path, options: dict,
             manual: dict, rig: Rig | Path | None = None) -> dict:
    """Synchronize one recording's clocks, measured alone: writes ``out_json`` and ``figure``.

    The workflow's ``sync_measured.json``; ``mmid.sync.session`` makes the recording's
    sync.json of it with its rig session's drift (a recording alone: the same bytes).

    ``options`` is the validated config section ``sync``; ``manual`` maps ``davis`` and
    ``evk4`` to a manual offset (µs) from the sequence sheet or None; ``rig`` (rig.yaml or
    its ``Rig``) gives the mounting that the EVK4's event-rate route takes the two cameras'
    shared view from (``mmid.sync.views``; without it, every event). Weak evidence without a
    manual offset raises SyncEvidenceWeak naming the recording and the failing figures; the
    diagnostic figure is then written next to ``figure`` as ``*.failed.png``. Inputs that
    cannot be synchronized as they are (no reference IMU, unsorted stamps) raise
    SyncInputError.
    """
    ingest_dir, out_json, figure = Path(ingest_dir), Path(out_json), Path(figure)
    layout = IngestLayout(ingest_dir)
    ref_path = layout.imu("d435i_imu")
    if not ref_path.exists():
        raise SyncInputError(f"{ingest_dir}: no reference IMU {ref_path}")
    ref = read_imu(ref_path)
    davis_path = layout.imu("davis_imu")
    davis = read_imu(davis_path) if davis_path.exists() else None
    dav_ev = layout.events("davis")
    evk_ev = layout.events("evk4")
    views, view_doc = _views(layout, rig, options)
    evk4 = (EventStream.from_parquet(evk_ev).with_packets(layout.event_packets("evk4"))
            if evk_ev.exists() else None)

    def run(views: dict | None, view_doc: dict) -> SyncResult:
        # A view of the whole sensor (the EVK4 inside the DAVIS's) is no filter: its events
        # are read once, as they are.
        keep = {cam: None if views is None or views[cam].all() else views[cam]
                for cam in EVENT_CAMERAS}
        evk4_view = (EventStream.from_parquet(evk_ev, keep["evk4"])
                     if evk_ev.exists() and keep["evk4"] is not None else None)
        davis_events = (EventStream.from_parquet(dav_ev, keep["davis"])
                        if dav_ev.exists() else None)
        return synchronize(ref, davis, davis_events, evk4, options, manual, evk4_view,
                           view_doc)

    result = run(views, view_doc)
    if views is not None and any(f.clock == "evk4" for f in result.failures):
        # The shared view holds fewer events (56 % of the DAVIS's pixels): on a short or
        # sparse recording its windows may no longer pass where every event's still do.
        whole = run(None, {"mode": "whole", "why": "the shared view's evidence: " + render(
            [f for f in result.failures if f.clock == "evk4"], "; ")})
        if not any(f.clock == "evk4" for f in whole.failures):
            log.warning("sync %s: evk4: the shared view's evidence fails its gates, every "
                        "event's passes: every event taken", ingest_dir)
            result = whole
    failed = _failed_figure(figure)
    if result.failures:
        plot_sync(result.estimates, failed, f"{ingest_dir}: clock synchronization FAILED")
        lines = render(result.failures, "\n  ")
        raise SyncEvidenceWeak(f"{ingest_dir}: clock synchronization has too little evidence "
                               f"(figure {failed}):\n  {lines}\nA manual offset in the sequence "
                               "sheet (davis_offset_us / evk4_offset_us) overrides an estimate.")
    if failed.exists():
        failed.unlink()
    plot_sync(result.estimates, figure, f"{ingest_dir}: clock synchronization")
    with atomic_path(out_json) as tmp:
        tmp.write_text(dumps_json(result.doc))
    for name, c in result.doc[DOC_CLOCKS].items():
        log.info("sync %s: %s offset %.1f us drift %.3f ppm%s", ingest_dir, name,
                 c[OFFSET_US], c[DRIFT] * 1e6, " (manual override)" if c.get(OVERRIDE)
                 else "")
    return result.doc
