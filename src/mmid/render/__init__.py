"""render: event representations for every sample window, written as the sample files.

The representations as pure functions of event arrays (x, y, t, p), tonic-style:
``accumulated_polarity``, ``sae``, ``behi``, ``tencode``, ``voxel_grid`` (and
``normalize_voxel_grid``) over a window ``[t_start, t_end)``, and EROS (``eros``,
``ErosSurface``) across windows; their conventions are in ``mmid.render.representations``.
``run_render(ingest_dir, sync_json, aligned_dir, out_dir, figure_dir, options, cameras,
samples)`` writes ``work/{rec}/render/``: per camera every sample's file (its aligned depth and
RGB, then its representations; ``mmid.formats.sample_layout``), files.json and meta.json, and
a preview. CLI: ``mmid render INGEST_DIR SYNC_JSON OUT_DIR [--aligned ALIGNED_DIR]``.
"""

from __future__ import annotations

from mmid.formats.sample_layout import REPRESENTATIONS, SAMPLE_DEFAULTS, sample_options
from mmid.render.eros import ErosSurface, eros, eros_decay
from mmid.render.events import EventError, canonical_events, check_events
from mmid.render.preview import preview_panel, write_preview
from mmid.render.representations import (
    accumulated_polarity,
    behi,
    normalize_voxel_grid,
    sae,
    tencode,
    voxel_grid,
)
from mmid.render.samples import SampleWriter, open_aligned, sample_members
from mmid.render.scratch import WindowScratch
from mmid.render.stage import render_options, run_render, run_render_rule
from mmid.render.store import EventStore
from mmid.render.stream import render_camera

__all__ = ["REPRESENTATIONS", "SAMPLE_DEFAULTS", "ErosSurface", "EventError", "EventStore",
           "SampleWriter", "WindowScratch", "accumulated_polarity", "behi", "canonical_events",
           "check_events", "eros", "eros_decay", "normalize_voxel_grid", "open_aligned",
           "preview_panel", "render_camera", "render_options", "run_render", "run_render_rule",
           "sae", "sample_members", "sample_options", "tencode", "voxel_grid", "write_preview"]
