"""The streaming pass: every representation for every window of one camera, the events read
once.

The event store is read row group by row group (only those the windows need) and every
configured representation is emitted for every sample window on the way: memory is bounded
by one window's events plus one row group, however long the recording. The EROS surface sees
every event from the start of the store in time order exactly once and never resets; a
sample's EROS frame is the surface just before its window end ``t_end`` (all events with
``t < t_end``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mmid.progress import Phases, Progress
from mmid.render.eros import ErosSurface
from mmid.render.events import check_events
from mmid.render.scratch import WindowScratch
from mmid.render.store import EventStore
from mmid.render.windows import window_ends


def render_camera(store: EventStore, t_end: np.ndarray, window_us: int,
                  emit: Callable[[int, dict[str, np.ndarray]], None], opts: dict,
                  cam: str = "") -> dict:
    """Stream one camera's events once and render every representation for every window.

    ``t_end`` (int64, non-decreasing) are the window ends in the camera's clock. Each window's
    frames go to ``emit(i, {repr: frame})`` in window order (the frames are reused buffers:
    copy what must outlive the call). Returns a summary with the event count of every window.
    """
    t_end = window_ends(t_end, cam)
    n = t_end.size
    t_start = t_end - window_us
    reprs = opts["representations"]
    bins = int(opts["voxel_bins"])
    w, h = store.width, store.height
    scratch = WindowScratch(w, h, [r for r in reprs if r != "eros"], bins)
    windowed = scratch.outputs()
    surface = ErosSurface(w, h, int(opts["eros_k"]), float(opts["eros_p"])) \
        if "eros" in reprs else None
    eros_frame = np.zeros((h, w), dtype=np.uint8)
    counts = np.zeros(n, dtype=np.int64)
    rows_read = _stream(store, t_start, t_end, scratch, windowed, surface, eros_frame, emit,
                        counts, cam)
    return {"samples": n, "window_us": window_us, "events_read": rows_read,
            "window_events": counts}


def _stream(store: EventStore, t_start: np.ndarray, t_end: np.ndarray,
            scratch: WindowScratch, windowed: dict, surface: ErosSurface | None,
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
    phases = Phases()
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
            check_events(bx[old:], by[old:], bt[old:], bp[old:], store.width, store.height,
                           t_prev=t_prev, where=where, offset=int(store.group_start[g]))
            if bt.size > old:
                t_prev = int(bt[-1])
            rows_read += bt.size - old
        phases.mark("events")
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
                phases.mark("eros")
            if windowed:
                scratch.render(bx[a:b], by[a:b], bt[a:b], bp[a:b], int(t_start[wi]),
                               int(t_end[wi]))
                frames.update(windowed)
                phases.mark("windowed representations")
            emit(wi, frames)
            phases.mark("sample file")
            counts[wi] = b - a
            wi += 1
            prog.update()
        if wi >= n:
            break
        # Everything buffered now lies before the next window's end: EROS can take it all.
        if surface is not None and eros_pos < bt.size:
            surface.update_checked(bx[eros_pos:], by[eros_pos:])
            eros_pos = bt.size
            phases.mark("eros")
        # Keep only what the next windows can still need.
        keep = int(np.searchsorted(bt, t_start[wi], side="left"))
        if keep:
            bt, bx, by, bp = bt[keep:], bx[keep:], by[keep:], bp[keep:]
            eros_pos = max(eros_pos - keep, 0)
        phases.mark("events")
    prog.close()
    phases.log(f"render {cam or store.path.name}", n, "sample")
    return rows_read
