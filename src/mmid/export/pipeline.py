"""export_recording: one recording's intermediates into its release folder, in one rename."""

from __future__ import annotations

import logging
from pathlib import Path

from mmid.errors import ExportInputError, ReleaseIncomplete
from mmid.export.clocks import clock_of, load_clocks
from mmid.export.digests import files_under, raw_digest
from mmid.export.meta import recording_meta
from mmid.export.samples import export_samples
from mmid.export.tables import export_events, export_frames, export_imu, export_triggers
from mmid.formats import calibration_result
from mmid.formats import release_layout as layout
from mmid.formats.file_entries import describe_file
from mmid.formats.files import atomic_path, dumps_json, read_json
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.sample_layout import REPRESENTATIONS, SAMPLE_DEFAULTS

log = logging.getLogger(__name__)

FRAME_STREAMS = ("d435i_color", "d435i_depth", "davis")

DEFAULT_OPTIONS: dict = {
    **SAMPLE_DEFAULTS,  # what a sample file holds: the render stage writes them
    "frames": list(FRAME_STREAMS),
    "frames_as_recorded": True,
    "imu": True,
    "events": True,
    "events_row_group": 1 << 20,
    "zstd_level": 3,
}


def export_options(options: dict | None) -> dict:
    """The export section over its defaults, the representations checked."""
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    unknown = set(opts["representations"]) - set(REPRESENTATIONS)
    if unknown:
        raise ExportInputError(f"export.representations: unknown {sorted(unknown)}")
    return opts


def export_recording(rec_id: str, row: dict, ingest_dir: Path, sync_json: Path,
                     calib_json: Path, aligned_dir: Path | None, render_dir: Path,
                     bag: Path | list[Path], out_dir: Path, options: dict,
                     cameras: list[str]) -> dict:
    """Write ``out_dir`` (the recording's release folder) from its intermediates.

    ``aligned_dir``/``render_dir`` hold one sub-folder per camera; the aligned directory is
    read only where render kept no copy of its samples' table (None: none needed, as in the
    workflow, where it is gone once render has read it). Returns the recording's metadata (also
    written as ``meta.json``). The folder appears in one rename on success.
    """
    ingest = IngestLayout(Path(ingest_dir))
    sync_json, calib_json = Path(sync_json), Path(calib_json)
    aligned_dir = None if aligned_dir is None else Path(aligned_dir)
    render_dir, out_dir = Path(render_dir), Path(out_dir)
    bag = [Path(b) for b in bag] if isinstance(bag, list | tuple) else Path(bag)
    opts = export_options(options)
    clocks = load_clocks(sync_json)
    sync_doc = read_json(sync_json)
    calib_doc = read_json(calib_json)
    raw = raw_digest(bag, opts.get("digest_cache"))
    with atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        counts: dict = {"events": {}, "imu": {}, "frames": {}, "samples": {}, "triggers": {}}
        if opts["events"]:
            (tmp / layout.EVENTS).mkdir()
            for cam in cameras:
                src = ingest.events(cam)
                if not src.exists():
                    raise ReleaseIncomplete(f"{src}: events of camera {cam!r} missing "
                                            f"({rec_id})")
                desc = export_events(ingest, cam, tmp, clock_of(clocks, cam, sync_json), opts)
                counts["events"][cam] = desc["count"]
                trig = ingest.triggers(cam)
                if trig.exists():
                    counts["triggers"][cam] = export_triggers(
                        trig, tmp / layout.trigger_table(cam), clock_of(clocks, cam, sync_json),
                        opts)
        if opts["imu"]:
            imu_files = sorted(ingest.imu_dir.glob("*.parquet"))
            if imu_files:
                (tmp / layout.IMU).mkdir()
            for src in imu_files:
                counts["imu"][src.stem] = export_imu(
                    src, tmp / layout.imu_table(src.stem), clock_of(clocks, src.stem, src),
                    opts)
        if opts["frames"]:
            (tmp / layout.FRAMES).mkdir()
            for stream in opts["frames"]:
                desc = export_frames(ingest, stream, tmp, clock_of(clocks, stream, sync_json),
                                     opts)
                counts["frames"][stream] = desc["count"]
        (tmp / layout.SAMPLES).mkdir()
        described: dict[str, dict] = {}  # files.json entries made while writing
        for cam in cameras:
            cam_calib = (calib_doc.get(calibration_result.CAMERAS) or calib_doc).get(cam)
            if cam_calib is None:
                raise ReleaseIncomplete(f"{calib_json}: no calibration for camera {cam!r}")
            desc, entries = export_samples(cam, aligned_dir, render_dir, tmp, cam_calib, opts)
            counts["samples"][cam] = desc["count"]
            described.update(entries)
        (tmp / layout.SYNC).write_text(dumps_json(sync_doc))
        (tmp / layout.CALIBRATION).write_text(dumps_json(calib_doc))
        if ingest.report.exists():
            (tmp / layout.INGEST_REPORT).write_text(dumps_json(read_json(ingest.report)))
        meta = recording_meta(rec_id, row, sync_doc, raw, bag, counts, opts, cameras)
        (tmp / layout.META).write_text(dumps_json(meta))
        files = {}
        for p in files_under(tmp):
            rel = p.relative_to(tmp).as_posix()
            files[rel] = described.get(rel) or describe_file(p, rel)
        (tmp / layout.FILES).write_text(dumps_json(files))
    log.info("exported %s: %d files into %s", rec_id, len(files) + 1, out_dir)
    return meta
