"""The render stage: every event representation for every sample window, in one streaming pass.

For each event camera the event store ``events/{cam}.parquet`` is read once, row group by row
group (``events/{cam}.index.npy`` finds the first and last row group needed), and every
configured representation is emitted for every sample window on the way. Memory is bounded by
one window's events plus one row group, however long the recording. The EROS surface sees every
event from the start of the store in time order exactly once and never resets; a sample's EROS
frame is the surface just before its window end ``t_end`` (all events with ``t < t_end``).

Windows are half-open, ``[t_end - L, t_end)``, ``t_end`` the sample's depth time in the camera's
clock (``mmid.sync.sample_times``), ``L`` the configured length or one depth period (the median
step of ``t_ref``). Windows of consecutive samples may overlap or leave gaps.

Outputs, ``out_dir/{cam}/``: the sample files themselves, ``{i:06d}.npz`` (mmid.formats.npz), each
holding the sample's reprojected arrays (read from reproject's ``aligned/{cam}/``) and its
representations (dtypes in docs/ARCHITECTURE.md), as the export options ask; ``files.json``
(size, sha256 and members of each, computed while writing); ``meta.json`` (window,
conventions, parameters, members); and the preview ``figure_dir/preview_{cam}.png``. Export
hard-links the sample files into the release, so the largest bytes of a release are written
once. Everything is written aside and moved into place.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid import drawing
from mmid import represent as R
from mmid.errors import BagError, ConfigError, MmidError, SyncError
from mmid.formats import arrow
from mmid.formats.files import atomic_path, read_json, sha256_file, write_json
from mmid.formats.npy import NpyRows
from mmid.formats.npz import DEFLATE_LEVELS, cast_member, check_cast, write_sample
from mmid.progress import Progress

log = logging.getLogger(__name__)

DEFAULT_OPTIONS = {
    "representations": list(R.REPRESENTATIONS),
    "window_us": None,
    "voxel_bins": 5,
    "eros_k": 7,
    "eros_p": 0.3,
    "preview_sample": None,
}

# What a sample file holds: the export options that decide it (render writes the files).
SAMPLE_DEFAULTS: dict = {
    "aligned": ["depth", "rgb"],
    "representations": list(R.REPRESENTATIONS),
    "dtypes": {},
    # Mostly empty in a window (events touch ~5-10% of the pixels): deflated, they cost less
    # CPU than writing their zeros; depth, rgb and eros are dense and go stored.
    "deflate": ["acc", "sae", "behi", "tencode", "voxel"],
    "deflate_level": 1,
}
ALIGNED_DTYPES = {"depth": np.float32, "rgb": np.uint8}

DTYPES = {"acc": np.int8, "sae": np.float32, "behi": np.uint8, "tencode": np.uint8,
          "eros": np.uint8, "voxel": np.float32}

CONVENTIONS = {
    "window": "half-open [t_end - window_us, t_end); t_end = the sample's depth time (t_ref) "
              "mapped into this camera's clock, microseconds",
    "polarity": "ON = 1 / +1 / True, OFF = 0 / -1 / False",
    "latest_event": "largest t; same pixel and same t: the event that comes last in the store",
    "acc": "int8 (N,H,W): sign of the per-pixel sum of +1 (ON) / -1 (OFF), in {-1,0,1}",
    "sae": "float32 (N,H,W): (t_latest - t_start) / window_us, in [0,1); empty pixels 0",
    "behi": "uint8 (N,H,W): 1 where any event fell in the window, else 0",
    "tencode": "uint8 (N,H,W,3), channel order RGB: ON (0,G,255), OFF (255,G,0), empty (0,0,0); "
               "G = 255 (t_end - t_latest) / window_us rounded half up (exact integers)",
    "eros": "uint8 (N,H,W): EROS surface (robotology/event-driven EROS::update) just before "
            "t_end, never reset during the recording; k = side of the square, decay "
            "d = p^(1/k); float64 state rounded half to even",
    "voxel": "float32 (N,B,H,W): E2VID events_to_voxel_grid of the window's events (t0, dT from "
             "its first and last event, polarity -1/+1), not normalized "
             "(mmid.represent.normalize_voxel_grid does E2VID's normalization)",
}


def _options(options: dict | None) -> dict:
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    unknown = set(opts) - set(DEFAULT_OPTIONS)
    if unknown:
        raise ConfigError(f"render: unknown option(s) {sorted(unknown)}")
    bad = [r for r in opts["representations"] if r not in R.REPRESENTATIONS]
    if bad or not opts["representations"]:
        raise ConfigError(f"render.representations: {opts['representations']!r} must be a "
                          f"non-empty subset of {list(R.REPRESENTATIONS)}")
    # Keep the canonical order so the same set always gives the same files and meta.
    opts["representations"] = [r for r in R.REPRESENTATIONS if r in opts["representations"]]
    if opts["window_us"] is not None and int(opts["window_us"]) <= 0:
        raise ConfigError(f"render.window_us: {opts['window_us']!r} must be positive")
    if int(opts["voxel_bins"]) < 1:
        raise ConfigError(f"render.voxel_bins: {opts['voxel_bins']!r} must be >= 1")
    R.eros_decay(int(opts["eros_k"]), float(opts["eros_p"]))
    return opts


def sample_options(export_options: dict | None, rendered: list[str]) -> dict:
    """The sample-file part of the export options, checked against what is rendered."""
    opts = {k: (export_options or {}).get(k, v) for k, v in SAMPLE_DEFAULTS.items()}
    missing = [r for r in opts["representations"] if r not in rendered]
    if missing:
        raise ConfigError(f"export.representations: {missing} are not rendered "
                          f"(render.representations: {rendered})")
    bad = [a for a in opts["aligned"] if a not in ALIGNED_DTYPES]
    if bad:
        raise ConfigError(f"export.aligned: unknown {bad} (choose from {list(ALIGNED_DTYPES)})")
    have = {**ALIGNED_DTYPES, **DTYPES}
    unknown = [m for m in opts["deflate"] if m not in have]
    if unknown:
        raise ConfigError(f"export.deflate: {unknown} are not sample members "
                          f"(choose from {list(have)})")
    level = opts["deflate_level"]
    if level is None:  # normalised away (nothing deflated): options passed on again
        level = SAMPLE_DEFAULTS["deflate_level"]
    if isinstance(level, bool) or not isinstance(level, int) or level not in DEFLATE_LEVELS:
        raise ConfigError(f"export.deflate_level: {level!r} is not one of libdeflate's levels 1-12")
    for name, want in opts["dtypes"].items():
        if name not in have:
            raise ConfigError(f"export.dtypes: {name!r} is not a sample member")
        check_cast(name, np.dtype(have[name]), want)
    # Only the members a file holds, in its order; the level means nothing without one:
    # settings that change no byte must not make the files differ.
    stored = [*opts["aligned"], *opts["representations"]]
    deflate = [m for m in stored if m in opts["deflate"]]
    return {**opts, "aligned": list(opts["aligned"]),
            "representations": list(opts["representations"]), "dtypes": dict(opts["dtypes"]),
            "deflate": deflate, "deflate_level": level if deflate else None}


class SampleWriter:
    """One camera's sample files, written as the streaming pass finishes each window.

    ``aligned``: the reprojected arrays by member name (one row per sample), read row by row
    into reused buffers. Calling it with a sample's rendered frames writes ``{i:06d}.npz``.
    """

    def __init__(self, cam_dir: Path, aligned: dict[str, NpyRows], opts: dict) -> None:
        self.cam_dir, self.aligned, self.opts = cam_dir, aligned, opts
        self.buffers = {name: np.empty(rows.shape[1:], rows.dtype)
                        for name, rows in aligned.items()}
        self.entries: dict[str, dict] = {}

    def __call__(self, i: int, frames: dict[str, np.ndarray]) -> None:
        members = {name: rows.row(i, self.buffers[name]) for name, rows in self.aligned.items()}
        members.update((r, frames[r]) for r in self.opts["representations"])
        members = {name: cast_member(name, a, self.opts["dtypes"])
                   for name, a in members.items()}
        name = f"{i:06d}.npz"
        self.entries[name] = write_sample(self.cam_dir / name, members, self.opts["deflate"],
                                          self.opts["deflate_level"] or 1)


def _stored_convention(name: str, dtype: str) -> str:
    if dtype == np.dtype(DTYPES[name]).name:
        return CONVENTIONS[name]
    return (f"{CONVENTIONS[name]}; stored as {dtype} (export.dtypes), so values are rounded "
            "to it (a value just below 1 may read as 1.0)")


def sample_members(aligned: dict[str, NpyRows], width: int, height: int, bins: int,
                   opts: dict) -> dict[str, dict]:
    """The dtype and shape of every member of a camera's sample files, in file order."""
    kinds = {a: (rows.dtype, rows.shape[1:]) for a, rows in aligned.items()}
    kinds.update((r, (DTYPES[r], _frame_shape(r, width, height, bins)))
                 for r in opts["representations"])
    return {name: {"dtype": np.dtype(opts["dtypes"].get(name, dt)).name,
                   "shape": [int(v) for v in shape]} for name, (dt, shape) in kinds.items()}


def open_aligned(aligned_dir: Path | None, names: list[str], n: int) -> dict[str, NpyRows]:
    """The reprojected arrays of one camera, checked to hold ``n`` samples."""
    if aligned_dir is None:
        return {}
    rows: dict[str, NpyRows] = {}
    try:
        for name in names:
            path = Path(aligned_dir) / f"{name}.npy"
            if not path.exists():
                raise MmidError(f"{path}: {name!r} is configured for the sample files but "
                                "missing")
            rows[name] = NpyRows(path)
            if rows[name].shape[0] != n:
                raise MmidError(f"{path}: {rows[name].shape[0]} samples, the sync's sample "
                                f"times give {n}")
    except BaseException:
        for r in rows.values():
            r.close()
        raise
    return rows


def window_length(t_ref: np.ndarray, window_us: int | None, where: str) -> int:
    """The window length: as configured, or one depth period (median step of ``t_ref``)."""
    if window_us is not None:
        return int(window_us)
    steps = np.diff(np.asarray(t_ref, dtype=np.int64))
    if steps.size == 0:
        raise ConfigError(f"{where}: fewer than two depth frames, so no depth period to use as "
                          "the window length; set render.window_us")
    period = int(np.rint(np.median(steps)))
    if period <= 0:
        raise SyncError(f"{where}: median depth frame step is {period} us")
    return period


# ---------------------------------------------------------------------------------------------
# The event store


class EventStore:
    """A camera's ``events/{cam}.parquet`` with its ``.json`` description and time index."""

    def __init__(self, ingest_dir: Path, cam: str) -> None:
        base = Path(ingest_dir) / "events"
        self.path = base / f"{cam}.parquet"
        desc_path = base / f"{cam}.json"
        index_path = base / f"{cam}.index.npy"
        for p in (self.path, desc_path, index_path):
            if not p.exists():
                raise BagError(f"{p}: missing (the event store of camera {cam!r})")
        desc = read_json(desc_path)
        try:
            self.width, self.height = int(desc["width"]), int(desc["height"])
            self.count = int(desc["count"])
            self.t0 = int(desc["t0_us"])
            self.step = int(desc["index_step_us"])
        except (KeyError, TypeError, ValueError) as exc:
            raise BagError(f"{desc_path}: needs width, height, count, t0_us, index_step_us "
                           f"({exc!r})") from exc
        self.index = np.load(index_path, allow_pickle=False)
        if (self.index.ndim != 1 or self.index.dtype.kind not in "iu"
                or (self.index.size and (self.index[0] < 0 or self.index[-1] > self.count))
                or np.any(np.diff(self.index) < 0)):
            raise BagError(f"{index_path}: not a non-decreasing row index within "
                           f"0..{self.count}")
        if self.step <= 0:
            raise BagError(f"{desc_path}: index_step_us={self.step} must be positive")
        self.file = pq.ParquetFile(self.path)
        meta = self.file.metadata
        self.group_rows = np.array([meta.row_group(g).num_rows
                                    for g in range(meta.num_row_groups)], dtype=np.int64)
        self.group_start = np.concatenate([[0], np.cumsum(self.group_rows)])
        if int(self.group_start[-1]) != self.count:
            raise BagError(f"{self.path}: {int(self.group_start[-1])} rows but {desc_path} "
                           f"says count={self.count}")
        names = set(self.file.schema_arrow.names)
        missing = {"t", "x", "y", "p"} - names
        if missing:
            raise BagError(f"{self.path}: missing column(s) {sorted(missing)}")

    def row_at_or_before(self, t: int) -> int:
        """A row no later than the first row with time >= ``t`` (from the index alone)."""
        if self.index.size == 0:
            return 0
        k = (t - self.t0) // self.step
        if k < 0:
            return 0
        return int(self.index[min(int(k), self.index.size - 1)])

    def row_at_or_after(self, t: int) -> int:
        """A row no earlier than the first row with time >= ``t`` (from the index alone)."""
        if self.index.size == 0:
            return self.count
        k = -((self.t0 - t) // self.step)  # ceil((t - t0) / step)
        if k < 0:
            return 0
        if k >= self.index.size:
            return self.count
        return int(self.index[k])

    def groups(self, row_lo: int, row_hi: int) -> list[int]:
        """Row groups holding any row of ``[row_lo, row_hi)``."""
        return [g for g in range(self.group_rows.size)
                if self.group_start[g + 1] > row_lo and self.group_start[g] < row_hi]

    def read_group(self, g: int) -> tuple[np.ndarray, ...]:
        table = self.file.read_row_group(g, columns=["t", "x", "y", "p"])
        out = []
        for name, dtype in (("t", np.int64), ("x", np.uint16), ("y", np.uint16),
                            ("p", np.uint8)):
            col = table.column(name)
            if col.null_count:
                raise BagError(f"{self.path}: row group {g}: column {name!r} has nulls")
            arr = arrow.to_numpy(col)
            if arr.dtype != dtype:
                if name == "p" and arr.dtype == np.bool_:
                    arr = arr.view(np.uint8)
                else:
                    raise BagError(f"{self.path}: row group {g}: column {name!r} is "
                                   f"{arr.dtype}, expected {np.dtype(dtype)}")
            out.append(arr)
        return tuple(out)


# ---------------------------------------------------------------------------------------------
# Outputs


def _frame_shape(name: str, width: int, height: int, bins: int) -> tuple[int, ...]:
    if name == "tencode":
        return (height, width, 3)
    if name == "voxel":
        return (bins, height, width)
    return (height, width)


# ---------------------------------------------------------------------------------------------
# The streaming pass


def render_camera(store: EventStore, t_end: np.ndarray, window_us: int,
                  emit: Callable[[int, dict[str, np.ndarray]], None], opts: dict,
                  cam: str = "") -> dict:
    """Stream one camera's events once and render every representation for every window.

    ``t_end`` (int64, non-decreasing) are the window ends in the camera's clock. Each window's
    frames go to ``emit(i, {repr: frame})`` in window order (the frames are reused buffers:
    copy what must outlive the call). Returns a summary with the event count of every window.
    """
    t_end = np.asarray(t_end, dtype=np.int64)
    if np.any(np.diff(t_end) < 0):
        i = int(np.flatnonzero(np.diff(t_end) < 0)[0]) + 1
        raise SyncError(f"{cam}: sample {i}: window end {int(t_end[i])} is before the "
                        f"previous one {int(t_end[i - 1])}")
    n = t_end.size
    t_start = t_end - window_us
    reprs = opts["representations"]
    bins = int(opts["voxel_bins"])
    w, h = store.width, store.height
    scratch = R.WindowScratch(w, h, [r for r in reprs if r != "eros"], bins)
    windowed = scratch.outputs()
    surface = R.ErosSurface(w, h, int(opts["eros_k"]), float(opts["eros_p"])) \
        if "eros" in reprs else None
    eros_frame = np.zeros((h, w), dtype=np.uint8)
    counts = np.zeros(n, dtype=np.int64)
    rows_read = _stream(store, t_start, t_end, scratch, windowed, surface, eros_frame, emit,
                        counts, cam)
    return {"samples": n, "window_us": window_us, "events_read": rows_read,
            "window_events": counts}


def _stream(store: EventStore, t_start: np.ndarray, t_end: np.ndarray,
            scratch: R.WindowScratch, windowed: dict, surface: R.ErosSurface | None,
            eros_frame: np.ndarray, emit: Callable, counts: np.ndarray, cam: str) -> int:
    n = t_end.size
    empty = (np.zeros(0, np.int64), np.zeros(0, np.uint16), np.zeros(0, np.uint16),
             np.zeros(0, np.uint8))
    if n == 0:
        return 0
    # EROS needs every event from the start of the store; the windows only their own.
    row_lo = 0 if surface is not None else store.row_at_or_before(int(t_start[0]))
    row_hi = store.row_at_or_after(int(t_end[-1]))
    groups = store.groups(row_lo, row_hi)
    bt, bx, by, bp = empty  # buffered events, in store order
    eros_pos = 0  # buffer position up to which EROS has seen the events
    t_prev = np.iinfo(np.int64).min
    wi = 0
    rows_read = 0
    prog = Progress(f"render {cam or store.path.name}", total=n)
    where = f"{store.path} row"
    for gi in range(len(groups) + 1):
        eof = gi == len(groups)
        if not eof:
            g = groups[gi]
            chunk = store.read_group(g)
            old = bt.size
            # Always copy: the kernels want writable, contiguous arrays (one compiled variant).
            bt, bx, by, bp = (np.concatenate([b, c]) for b, c in
                              zip((bt, bx, by, bp), chunk, strict=True))
            R.check_events(bx[old:], by[old:], bt[old:], bp[old:], store.width, store.height,
                           t_prev=t_prev, where=where, offset=int(store.group_start[g]))
            if bt.size > old:
                t_prev = int(bt[-1])
            rows_read += bt.size - old
        t_hi = int(bt[-1]) if bt.size else None
        # A window is complete once an event at or after its end has been read (or at EOF).
        while wi < n and (eof or (t_hi is not None and t_end[wi] <= t_hi)):
            a = int(np.searchsorted(bt, t_start[wi], side="left"))
            b = int(np.searchsorted(bt, t_end[wi], side="left"))
            b = max(a, b)
            frames = {}
            if surface is not None:
                e = max(eros_pos, b)
                surface.update_checked(bx[eros_pos:e], by[eros_pos:e])
                eros_pos = e
                frames["eros"] = surface.frame(out=eros_frame)
            if windowed:
                scratch.render(bx[a:b], by[a:b], bt[a:b], bp[a:b], int(t_start[wi]),
                               int(t_end[wi]))
                frames.update(windowed)
            emit(wi, frames)
            counts[wi] = b - a
            wi += 1
            prog.update()
        if wi >= n:
            break
        # Everything buffered now lies before the next window's end: EROS can take it all.
        if surface is not None and eros_pos < bt.size:
            surface.update_checked(bx[eros_pos:], by[eros_pos:])
            eros_pos = bt.size
        # Keep only what the next windows can still need.
        keep = int(np.searchsorted(bt, t_start[wi], side="left"))
        if keep:
            bt, bx, by, bp = bt[keep:], bx[keep:], by[keep:], bp[keep:]
            eros_pos = max(eros_pos - keep, 0)
    prog.close()
    return rows_read


# ---------------------------------------------------------------------------------------------
# Previews


_PREVIEW_WIDTH = 320  # pixels per panel
_PREVIEW_LABELS = {"acc": "Acc. polarity", "sae": "SAE", "behi": "BEHI", "tencode": "Tencode",
                   "eros": "EROS", "voxel": "Voxel grid (sum of bins)"}


def _diverging(v: np.ndarray, scale: float) -> np.ndarray:
    """Blue (-scale) through white (0) to red (+scale), RGB uint8: matplotlib's 'bwr'."""
    a = np.clip(v / (scale or 1.0), -1.0, 1.0)[..., None]
    white = np.ones(3, np.float32)
    rgb = np.where(a < 0, white + a * np.array([1, 1, 0], np.float32),
                   white - a * np.array([0, 1, 1], np.float32))
    return (255 * rgb + 0.5).astype(np.uint8)


def preview_panel(name: str, frame: np.ndarray) -> np.ndarray:
    """One representation as an RGB uint8 image, coloured as the dataset paper shows it."""
    import cv2

    if name == "acc":
        return _diverging(frame.astype(np.float32), 1.0)
    if name == "voxel":
        total = frame.sum(axis=0, dtype=np.float32)
        return _diverging(total, float(np.abs(total).max()))
    if name == "sae":
        grey = (255 * np.clip(frame, 0, 1) + 0.5).astype(np.uint8)
        return cv2.applyColorMap(grey, cv2.COLORMAP_VIRIDIS)[..., ::-1]
    if name == "tencode":
        return frame
    grey = (frame * 255).astype(np.uint8) if name == "behi" else frame.astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


def write_preview(path: Path, frames: dict[str, np.ndarray], title: str) -> None:
    """One sample's representations side by side (as the dataset paper's Fig. 1), a PNG.

    Drawn with OpenCV, not matplotlib: the figure library's import and layout were a fifth
    of a recording's render at the EVK4's resolution.
    """
    panels = []
    for name in (r for r in R.REPRESENTATIONS if r in frames):
        img = drawing.resized(preview_panel(name, frames[name]), _PREVIEW_WIDTH)
        panels.append(np.vstack([drawing.text_bar(_PREVIEW_WIDTH, _PREVIEW_LABELS[name]), img,
                                 np.full((4, _PREVIEW_WIDTH, 3), 255, np.uint8)]))
    body = (drawing.side_by_side(panels) if panels
            else np.full((26, _PREVIEW_WIDTH, 3), 255, np.uint8))
    drawing.write_png(path, np.vstack([drawing.text_bar(body.shape[1], title, 24, 0.5), body]))


def _preview_frames(cam_dir: Path, reprs: list[str], i: int) -> dict[str, np.ndarray]:
    with np.load(cam_dir / f"{i:06d}.npz") as z:
        return {r: z[r] for r in reprs}


# ---------------------------------------------------------------------------------------------
# Entry point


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
    from mmid import sync  # the single definition of a sample, shared with reproject, export

    ingest_dir, out_dir, figure_dir = Path(ingest_dir), Path(out_dir), Path(figure_dir)
    opts = _options(options)
    if samples is None:  # no export options: the files hold what is rendered
        samples = {"representations": opts["representations"]}
    if aligned_dir is None:
        samples = {**samples, "aligned": []}
    sample_opts = sample_options(samples, opts["representations"])
    # only what the sample files store is rendered
    opts["representations"] = [r for r in opts["representations"]
                               if r in sample_opts["representations"]]
    clocks = sync.load_sync(sync_json)
    samples_t = sync.sample_times(ingest_dir, clocks, list(cameras))
    window_us = window_length(samples_t["t_ref"], opts["window_us"], str(ingest_dir))
    bins = int(opts["voxel_bins"])
    summary: dict = {}
    previews: list[tuple[Path, dict, str]] = []
    with atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        for cam in cameras:
            store = EventStore(ingest_dir, cam)
            t_end = samples_t[f"t_{cam}"]
            log.info("render %s: %d samples, window %d us, %d x %d, %d events", cam, t_end.size,
                     window_us, store.width, store.height, store.count)
            cam_aligned = None if aligned_dir is None else Path(aligned_dir) / cam
            aligned = open_aligned(cam_aligned, sample_opts["aligned"], int(t_end.size))
            try:
                (tmp / cam).mkdir()
                writer = SampleWriter(tmp / cam, aligned, sample_opts)
                res = render_camera(store, t_end, window_us, writer, opts, cam)
            finally:
                for rows in aligned.values():
                    rows.close()
            index = None if cam_aligned is None else cam_aligned / "samples.parquet"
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
                    r: {**members[r], "shape": [int(t_end.size), *members[r]["shape"]],
                        "convention": _stored_convention(r, members[r]["dtype"])}
                    for r in opts["representations"]},
                "members": members,
                "sample_options": sample_opts,
                # which reprojection the files hold: export checks it against its own
                "aligned_index_sha256": sha256_file(index) if index and index.exists() else None,
                "conventions": {k: CONVENTIONS[k] for k in ("window", "polarity",
                                                            "latest_event")},
                "tencode_channels": "RGB",
                "parameters": {
                    "voxel_bins": bins,
                    "eros_k": int(opts["eros_k"]),
                    "eros_p": float(opts["eros_p"]),
                    "eros_decay": R.eros_decay(int(opts["eros_k"]), float(opts["eros_p"])),
                },
                "t_end_us": [int(v) for v in t_end],
                "window_events": [int(v) for v in counts],
                "events_read": int(res["events_read"]),
            }
            write_json(tmp / cam / "meta.json", meta)
            write_json(tmp / cam / "files.json", writer.entries)
            if t_end.size:
                pick = opts["preview_sample"]
                i = int(np.argmax(counts)) if pick is None else int(pick)
                if not 0 <= i < t_end.size:
                    raise ConfigError(f"render.preview_sample: {i} is not a sample of "
                                      f"{cam} (0..{t_end.size - 1})")
                frames = _preview_frames(tmp / cam, opts["representations"], i)
                title = (f"{cam}: sample {i}, window [{int(t_end[i]) - window_us}, "
                         f"{int(t_end[i])}) us, {int(counts[i])} events")
            else:
                frames, title = {}, f"{cam}: no samples"
            previews.append((figure_dir / f"preview_{cam}.png", frames, title))
            summary[cam] = {**res, "samples": int(t_end.size), "preview": previews[-1][0]}
    for path, frames, title in previews:
        write_preview(path, frames, title)
    return summary


def _cmd(args: argparse.Namespace) -> int:
    from mmid.config import load_config

    config = load_config(args.config)
    cameras = args.cameras or config["cameras"]
    out = Path(args.out_dir)
    figure_dir = Path(args.figure_dir) if args.figure_dir else out.parent / "qa"
    # with the aligned arrays the files are the workflow's, so the export options decide
    # them; without, they hold what is rendered
    summary = run_render(Path(args.ingest_dir), Path(args.sync_json),
                         Path(args.aligned) if args.aligned else None, out, figure_dir,
                         config.get("render", {}), cameras,
                         config.get("export", {}) if args.aligned else None)
    for cam, s in summary.items():
        print(f"{cam}: {s['samples']} samples, window {s['window_us']} us, "
              f"{s['events_read']} events read -> {out / cam}")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("render", help="event representations for every sample window",
                              description=__doc__.splitlines()[0])
    p.add_argument("ingest_dir", metavar="INGEST_DIR")
    p.add_argument("sync_json", metavar="SYNC_JSON")
    p.add_argument("out_dir", metavar="OUT_DIR")
    p.add_argument("--config", help="config.yaml (its render section and cameras)")
    p.add_argument("--cameras", nargs="+", choices=["davis", "evk4"],
                   help="cameras to render (default: the config's)")
    p.add_argument("--figure-dir", help="where previews go (default: OUT_DIR/../qa)")
    p.add_argument("--aligned", metavar="ALIGNED_DIR",
                   help="reproject's output: its depth and RGB go into the sample files "
                        "(without it they hold the representations only)")
    p.set_defaults(func=_cmd)
