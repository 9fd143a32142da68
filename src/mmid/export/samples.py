"""The render stage's sample files, hard-linked into the recording folder, and their index."""

from __future__ import annotations

from pathlib import Path

from mmid.errors import ExportInputError, ReleaseIncomplete
from mmid.export.publish import link_or_copy
from mmid.export.tables import write_table
from mmid.formats import arrow, calibration_result
from mmid.formats import release_layout as layout
from mmid.formats.aligned_layout import AlignedLayout
from mmid.formats.files import dumps_json, read_json, sha256_file
from mmid.formats.release_layout import SAMPLE_SCHEMA
from mmid.formats.sample_layout import (
    SAMPLE_DEFAULTS,
    RenderLayout,
    deflated_members,
    sample_file_name,
    sample_options,
)

# The index columns taken over from the aligned samples as they are (all but "file").
ALIGNED_COLUMNS = tuple(n for n in SAMPLE_SCHEMA.names if n != "file")


def export_samples(cam: str, aligned_dir: Path | None, render_dir: Path, rec_dir: Path,
                   calib: dict, options: dict) -> tuple[dict, dict[str, dict]]:
    """The render stage's sample files, hard-linked in; their index as Parquet.

    ``render_dir``: the recording's render directory, with the aligned samples' table render
    read (``RenderLayout.samples``); ``aligned_dir`` (reproject's) is read only where render
    kept no copy (a render without the aligned arrays). Writes the camera's samples into the
    recording folder ``rec_dir``. Returns the camera's description and the sample files'
    files.json entries (by path relative to the recording folder), as render computed them
    while writing.
    """
    render = RenderLayout(render_dir)
    samples_pq = render.samples(cam)
    if not samples_pq.exists() and aligned_dir is not None:
        samples_pq = AlignedLayout(aligned_dir).samples(cam)
    if not samples_pq.exists():
        raise ReleaseIncomplete(f"{samples_pq}: aligned samples missing for camera {cam!r}")
    table = arrow.read_parquet(samples_pq)
    n = table.num_rows
    meta_path, files_path = render.meta(cam), render.files(cam)
    for path in (meta_path, files_path):
        if not path.exists():
            raise ReleaseIncomplete(f"{path}: missing (the render stage's sample files of "
                                    f"{cam!r})")
    meta = read_json(meta_path)
    want = {k: options[k] for k in SAMPLE_DEFAULTS}
    if meta.get("sample_options") != sample_options(want, list(want["representations"])):
        raise ExportInputError(f"{render.camera_dir(cam)}: rendered with sample options "
                               f"{meta.get('sample_options')}, the export's are {want}: "
                               "render again with these export options")
    if meta.get("aligned_index_sha256") not in (None, sha256_file(samples_pq)):
        raise ExportInputError(f"{render.camera_dir(cam)}: rendered from other aligned "
                               f"samples than {samples_pq} (reprojected again since): "
                               "render again")
    rendered = read_json(files_path)
    names = [sample_file_name(i) for i in range(n)]
    if set(rendered) != set(names):
        raise ExportInputError(f"{files_path}: lists {len(rendered)} sample files, "
                               f"{samples_pq} lists {n} samples")
    (rec_dir / layout.sample_dir(cam)).mkdir(parents=True)
    entries: dict[str, dict] = {}
    for i, name in enumerate(names):
        src = render.sample(cam, i)
        if not src.is_file() or src.stat().st_size != rendered[name]["size"]:
            raise ReleaseIncomplete(f"{src}: missing or not the size {files_path} records")
        link_or_copy(src, rec_dir / layout.sample_file(cam, i))
        entries[layout.sample_file(cam, i)] = rendered[name]
    index = arrow.table({
        **{c: arrow.to_numpy(table.column(c)) for c in ALIGNED_COLUMNS},
        "file": arrow.strings([layout.sample_file(cam, i) for i in range(n)]),
    }, SAMPLE_SCHEMA)
    write_table(rec_dir / layout.sample_table(cam), index, options)
    desc = {"camera": cam, "count": n, "members": meta["members"],
            "deflated": deflated_members(meta["sample_options"]),
            "sparse": meta["sample_options"]["sparse"],
            "camera_model": {k: calib[k] for k in ("width", "height", "K", "D")
                             if k in calib},
            "T_cam_ref": calib.get(calibration_result.T_CAM_REF),
            "render": render_description(meta, options["representations"]),
            "time_base": "t_ref: window end, reference clock (d435i), microseconds"}
    (rec_dir / layout.sample_meta(cam)).write_text(dumps_json(desc))
    return desc, entries


def render_description(meta: dict, representations: list[str]) -> dict:
    """The render stage's meta.json as released: parameters and conventions.

    Its per-sample ``t_end_us`` are in the camera's clock (the release keeps only reference
    time; they are ``to_sensor(t_ref)``); members and sample options are described beside it,
    and the aligned index's checksum concerns work/ files only.
    """
    out = {k: v for k, v in meta.items()
           if k not in ("t_end_us", "representations", "events_read", "samples", "members",
                        "sample_options", "aligned_index_sha256")}
    reps = meta.get("representations") or {}
    out["representation_conventions"] = {name: reps[name].get("convention")
                                         for name in representations
                                         if isinstance(reps.get(name), dict)}
    return out
