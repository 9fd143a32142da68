"""The render stage's run: every camera of a recording, its sample files, meta and preview.

Windows are half-open, ``[t_end - L, t_end)``, ``t_end`` the sample's depth time in the camera's
clock (``mmid.formats.sample_times``), ``L`` the configured length or one depth period (the
median step of ``t_ref``).

Outputs, ``out_dir/{cam}/`` (``mmid.formats.sample_layout.RenderLayout``): the sample files
themselves, ``{i:06d}.npz`` (mmid.formats.npz), each holding the sample's reprojected arrays
(read from reproject's ``aligned/{cam}/``) and its representations, as the export options ask;
``files.json`` (size, sha256 and members of each, computed while writing); ``meta.json``
(window, conventions, parameters, members); and the preview ``figure_dir/preview_{cam}.png``.
Export hard-links the sample files into the release, so the largest bytes of a release are
written once. Everything is written aside and moved into place.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import numpy as np

from mmid.errors import ConfigError
from mmid.formats.aligned_layout import AlignedLayout
from mmid.formats.clock_mapping import load_sync
from mmid.formats.files import atomic_path, sha256_file, write_json
from mmid.formats.sample_layout import (
    CONVENTIONS,
    DTYPES,
    REPRESENTATIONS,
    SUPPORT,
    RenderLayout,
    frame_shape,
    sample_options,
    stored_convention,
)
from mmid.formats.sample_times import T_REF, camera_time, sample_times
from mmid.render.eros import eros_decay
from mmid.render.preview import preview_frames, write_preview
from mmid.render.samples import SampleWriter, open_aligned, sample_members
from mmid.render.store import EventStore
from mmid.render.stream import render_camera
from mmid.render.windows import window_length

log = logging.getLogger(__name__)

DEFAULT_OPTIONS = {
    "representations": list(REPRESENTATIONS),
    "window_us": None,
    "voxel_bins": 5,
    "eros_k": 7,
    "eros_p": 0.3,
    "preview_sample": None,
}


def render_options(options: dict | None) -> dict:
    """The render section of the config, defaults in, checked and in canonical order."""
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    unknown = set(opts) - set(DEFAULT_OPTIONS)
    if unknown:
        raise ConfigError(f"render: unknown option(s) {sorted(unknown)}")
    bad = [r for r in opts["representations"] if r not in REPRESENTATIONS]
    if bad or not opts["representations"]:
        raise ConfigError(f"render.representations: {opts['representations']!r} must be a "
                          f"non-empty subset of {list(REPRESENTATIONS)}")
    # Keep the canonical order so the same set always gives the same files and meta.
    opts["representations"] = [r for r in REPRESENTATIONS if r in opts["representations"]]
    if opts["window_us"] is not None and int(opts["window_us"]) <= 0:
        raise ConfigError(f"render.window_us: {opts['window_us']!r} must be positive")
    if int(opts["voxel_bins"]) < 1:
        raise ConfigError(f"render.voxel_bins: {opts['voxel_bins']!r} must be >= 1")
    eros_decay(int(opts["eros_k"]), float(opts["eros_p"]))
    return opts


def run_render(ingest_dir: Path, sync_json: Path, aligned_dir: Path | None, out_dir: Path,
               figure_dir: Path, options: dict, cameras: list[str],
               samples: dict | None = None) -> dict:
    """Render every configured representation for every sample of every camera, and write
    each sample's file.

    ``aligned_dir``: reproject's output (``{cam}/{depth,rgb}.npy``), whose arrays the sample
    files hold beside the representations; None for representation-only files. ``samples``:
    the export options deciding the files (``SAMPLE_DEFAULTS``' keys; None: the rendered
    representations in their own dtypes, deflated or stored as ``SAMPLE_DEFAULTS`` says).
    Only the representations the files store are rendered. Writes
    ``out_dir/{cam}/{i:06d}.npz``, ``files.json`` and ``meta.json`` (the whole ``out_dir``
    appears at once) and ``figure_dir/preview_{cam}.png``. Returns a summary per camera.
    """
    ingest_dir, out_dir, figure_dir = Path(ingest_dir), Path(out_dir), Path(figure_dir)
    opts = render_options(options)
    if samples is None:  # no export options: the files hold what is rendered
        samples = {"representations": opts["representations"]}
    if aligned_dir is None:
        samples = {**samples, "aligned": []}
    sample_opts = sample_options(samples, opts["representations"])
    # only what the sample files store is rendered
    opts["representations"] = [r for r in opts["representations"]
                               if r in sample_opts["representations"]]
    clocks = load_sync(sync_json)
    samples_t = sample_times(ingest_dir, clocks, list(cameras))
    window_us = window_length(samples_t[T_REF], opts["window_us"], str(ingest_dir))
    bins = int(opts["voxel_bins"])
    aligned_layout = None if aligned_dir is None else AlignedLayout(aligned_dir)
    summary: dict = {}
    previews: list[tuple[Path, dict, str]] = []
    with atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        layout = RenderLayout(tmp)
        for cam in cameras:
            store = EventStore(ingest_dir, cam)
            t_end = samples_t[camera_time(cam)]
            log.info("render %s: %d samples, window %d us, %d x %d, %d events", cam, t_end.size,
                     window_us, store.width, store.height, store.count)
            cam_aligned = None if aligned_layout is None else aligned_layout.camera_dir(cam)
            aligned = open_aligned(cam_aligned, sample_opts["aligned"], int(t_end.size))
            try:
                layout.camera_dir(cam).mkdir()
                writer = SampleWriter(layout.camera_dir(cam), aligned, sample_opts)
                res = render_camera(store, t_end, window_us, writer, opts, cam)
                writer.phases.log(f"render {cam}, of which the sample files", int(t_end.size),
                                  "sample", log)
            finally:
                for rows in aligned.values():
                    rows.close()
            index = None if aligned_layout is None else aligned_layout.samples(cam)
            counts = res.pop("window_events")
            members = sample_members(aligned, store.width, store.height, bins, sample_opts)
            meta = {
                "camera": cam,
                "width": store.width,
                "height": store.height,
                "samples": int(t_end.size),
                "window_us": window_us,
                "window_us_configured": opts["window_us"],
                "representations": {
                    r: {"dtype": dtype, "shape": [int(t_end.size), *frame_shape(
                            r, store.width, store.height, bins)],
                        "convention": stored_convention(r, dtype)}
                    for r in opts["representations"]
                    for dtype in [np.dtype(sample_opts["dtypes"].get(r, DTYPES[r])).name]},
                "members": members,
                "sample_options": sample_opts,
                # which reprojection the files hold: export checks it against its own
                "aligned_index_sha256": sha256_file(index) if index and index.exists() else None,
                "conventions": {k: CONVENTIONS[k] for k in (
                    "window", "polarity", "latest_event",
                    *(["depth"] if "depth" in sample_opts["aligned"] else []),
                    *([SUPPORT] if SUPPORT in members else []))},
                "tencode_channels": "RGB",
                "parameters": {
                    "voxel_bins": bins,
                    "eros_k": int(opts["eros_k"]),
                    "eros_p": float(opts["eros_p"]),
                    "eros_decay": eros_decay(int(opts["eros_k"]), float(opts["eros_p"])),
                },
                "t_end_us": [int(v) for v in t_end],
                "window_events": [int(v) for v in counts],
                "events_read": int(res["events_read"]),
            }
            write_json(layout.meta(cam), meta)
            if index is not None and index.exists():
                shutil.copyfile(index, layout.samples(cam))
            write_json(layout.files(cam), writer.entries)
            if t_end.size:
                pick = opts["preview_sample"]
                i = int(np.argmax(counts)) if pick is None else int(pick)
                if not 0 <= i < t_end.size:
                    raise ConfigError(f"render.preview_sample: {i} is not a sample of "
                                      f"{cam} (0..{t_end.size - 1})")
                frames = preview_frames(layout.camera_dir(cam), opts["representations"], i)
                title = (f"{cam}: sample {i}, window [{int(t_end[i]) - window_us}, "
                         f"{int(t_end[i])}) us, {int(counts[i])} events")
            else:
                frames, title = {}, f"{cam}: no samples"
            previews.append((figure_dir / f"preview_{cam}.png", frames, title))
            summary[cam] = {**res, "samples": int(t_end.size), "preview": previews[-1][0]}
    for path, frames, title in previews:
        write_preview(path, frames, title)
    return summary


def run_render_rule(ingest_dir: Path, sync_json: Path, aligned_dir: Path, out_dir: Path,
                    previews: list[Path], options: dict, cameras: list[str],
                    samples: dict) -> dict:
    """``run_render`` as the workflow's rule runs it: the previews go to the folder of the
    paths the rule names for them (``out_dir`` itself where it names none)."""
    figure_dir = Path(previews[0]).parent if previews else Path(out_dir)
    return run_render(ingest_dir, sync_json, aligned_dir, out_dir, figure_dir, options, cameras,
                      samples)
