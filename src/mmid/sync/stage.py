"""The stage run: one recording's ingest directory to its sync.json and QA figure."""

from __future__ import annotations

import logging
from pathlib import Path

from mmid.errors import SyncEvidenceWeak, SyncInputError
from mmid.formats.clock_mapping import DOC_CLOCKS, DRIFT, OFFSET_US, OVERRIDE
from mmid.formats.files import atomic_path, dumps_json
from mmid.formats.ingest_layout import IngestLayout
from mmid.sync.figure import plot_sync
from mmid.sync.gate import render
from mmid.sync.inputs import EventStream, read_imu
from mmid.sync.mappings import synchronize

log = logging.getLogger(__name__)


def _failed_figure(figure: Path) -> Path:
    return figure.with_name(figure.stem + ".failed" + figure.suffix)


def run_sync(ingest_dir: Path, out_json: Path, figure: Path, options: dict,
             manual: dict) -> dict:
    """Synchronize one recording's clocks: writes ``out_json`` (sync.json) and ``figure``.

    ``options`` is the validated config section ``sync``; ``manual`` maps ``davis`` and
    ``evk4`` to a manual offset (µs) from the sequence sheet or None. Weak evidence without a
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
    evk4 = (EventStream.from_parquet(evk_ev).with_packets(layout.event_packets("evk4"))
            if evk_ev.exists() else None)
    result = synchronize(ref, davis,
                         EventStream.from_parquet(dav_ev) if dav_ev.exists() else None,
                         evk4, options, manual)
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
