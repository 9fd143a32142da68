"""The residual misalignment of a released recording, measured in its samples: how far (px)
the reprojected depth's edges sit from the events' edges.

A released sample holds the depth reprojected into the event camera (``depth``) and the time of
the latest event at each pixel of its window (``sae``, 0 to 1 over the window). Where the
extrinsic is right, a depth edge (a silhouette) lies on the pixels that fired last, since a
moving silhouette is an intensity edge too; where it is off by a rotation, every depth edge is
displaced by about the same shift in the image. So the figure is the shift of the depth edges
that brings them closest to the recent event pixels (the minimum over shifts of the mean capped
distance, refined to a fraction of a pixel), not the distance itself: the distance depends on
the scene (how many silhouettes show as event edges, how many events the noise adds; the dim
corridor's calibration reads 4.7 px at 0.06 deg of true error), the position of the minimum
does not. Only the window's last part counts (``RECENT``): over the whole window an edge
smears along the motion, and the minimum with it.

Along an axis where the distance barely changes with the shift (a corridor's silhouettes are
mostly vertical, so they say little about a vertical shift; events of noise only say nothing)
there is no minimum to locate: that axis is not measured, and with neither axis the residual
is None, which the QA page shows instead of a guess. Nor is an axis whose minimum a few samples
make: drawn again from the samples (with replacement, ``RESAMPLES`` times, a fixed seed), its
minimum must be located in a share ``MIN_LOCATED`` of the draws. The demo's dim split office is the
case: its DAVIS edges are all in seven samples of a quick pan, where the events trail the
silhouettes; pooled they put the minimum 4.2 px off in x (its truth: 0.2 px), redrawn they
locate it in half the draws. What remains is the events' own lag (the
contrast threshold makes events trail a moving edge by a few ms; samples moving left and
right are about 2 px apart in the corridor) and a scene's bias: on the demo rows the minimum
lies up to 2.3 px (DAVIS, office) / 1.3 px (EVK4) off the true depth-edge displacement (about
1 px of it the D435i's edge dropouts, which erode a foreground on the side where the event
camera sees its silhouette against the background; the other side is holes), while
it follows an added misalignment one for one (benchmarks/history/release_qa.md). The QA
bounds allow for that, so this catches gross misalignments, not the truth's 0.1 deg. The
samples are read as released (``mmid.formats.release_layout``); nothing is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from mmid.calibrate.images import depth_edges
from mmid.formats import release_layout as layout
from mmid.formats.sample_layout import load_sample

# Shifts searched, each way (px): a residual beyond it reads as at least this much.
SEARCH_PX = 8
# Each depth-edge pixel's distance to the nearest event pixel is capped, so that silhouettes
# with no events near them add a constant, not a pull.
CAP_PX = 5.0
# Samples read per camera, evenly spread over the recording: the figure's precision comes
# from the edge pixels, and tens of samples give tens of thousands of them.
MAX_SAMPLES = 40
# Below these the minimum is not measured: too few depth-edge pixels, or a distance that rises
# by less than MIN_RISE_PX (px) RISE_PX pixels either side of its minimum (a flat or doubled
# minimum has no position; on the demo rows a located one rises by 0.08-0.4 px, a flat one by
# 0.01-0.04).
MIN_EDGE_PIXELS = 500
MIN_RISE_PX = 0.05
RISE_PX = 2
# A minimum on the search's edge stands for a shift of at least SEARCH_PX only where it lies
# this far (px) below the unshifted distance: a gross misalignment brings the edges that much
# closer; a scene whose sparse edges drift slowly one way does not (a 10.7-s teleoperated
# corridor row: 0.21 px lower at the corner, its true edge error 0.7 px).
MIN_EDGE_DROP_PX = 0.5
# The part of the window whose events mark where the edges are at its end: the last fifth
# (about 7 ms of a 30 Hz sample's window, a few contrast-threshold lags).
RECENT = 0.8
# An axis is measured only where the samples redrawn with replacement locate its minimum in
# this share of RESAMPLES draws. On the demo rows, with the depth as released and moved 4 px
# each way, the axes located pooled are located in 0.71-1.0 of the draws, except the split
# office's (0.17-0.51; its DAVIS x 4.2 px off a true 0.2 px); mostly 1.0 or 0.0 elsewhere.
RESAMPLES = 200
MIN_LOCATED = 0.6


@dataclass(frozen=True)
class Alignment:
    """The best shift (px, x right and y down) of the depth edges onto the recent event
    pixels, and the mean capped distance at no shift and at the best one. ``shift`` is None
    where neither axis has a measurable minimum; an axis without one is 0 in it and named in
    ``unmeasured``."""

    shift: tuple[float, float] | None
    residual_px: float | None  # the length of ``shift`` over the measured axes
    unmeasured: tuple[str, ...]
    distance_px: float  # at no shift
    best_distance_px: float
    edge_pixels: int
    samples: int


def distance_grid(depth: np.ndarray, events: np.ndarray, search: int = SEARCH_PX,
                  cap: float = CAP_PX) -> tuple[np.ndarray, int]:
    """Summed capped distances from the depth edges shifted by (dy, dx) in [-search, search]
    to the nearest event pixel (``events`` nonzero; grid indexed [dy + search, dx + search]),
    and how many edge pixels were summed (those at least ``search`` from the image border)."""
    grid = np.zeros((2 * search + 1, 2 * search + 1))
    edges = depth_edges(depth)
    obs = np.asarray(events) != 0
    if not edges.any() or not obs.any():
        return grid, 0
    dist = cv2.distanceTransform((~obs).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    h, w = depth.shape
    ys, xs = np.nonzero(edges)
    inside = (xs >= search) & (xs < w - search) & (ys >= search) & (ys < h - search)
    ys, xs = ys[inside], xs[inside]
    for i, dy in enumerate(range(-search, search + 1)):
        for j, dx in enumerate(range(-search, search + 1)):
            grid[i, j] = float(np.minimum(dist[ys + dy, xs + dx], cap).sum())
    return grid, int(ys.size)


def _vertex(a: float, b: float, c: float) -> float:
    """Offset of the minimum of the parabola through (-1, a), (0, b), (1, c)."""
    d = a - 2.0 * b + c
    return float(np.clip(0.5 * (a - c) / d, -0.5, 0.5)) if d > 0 else 0.0


def _rise(profile: np.ndarray, k: int) -> float:
    """How much the distance rises from the minimum at ``k`` to ``RISE_PX`` either side (the
    smaller side; only the side inside the grid where the minimum is near its edge)."""
    sides = [float(profile[i]) for i in (k - RISE_PX, k + RISE_PX) if 0 <= i < profile.size]
    return min(sides) - float(profile[k])


def best_shift(mean: np.ndarray, min_rise: float = MIN_RISE_PX
               ) -> tuple[float | None, float | None]:
    """The minimum of a mean-distance grid, refined by a parabola along each axis: (dx, dy),
    each None where the distance through the minimum along that axis rises by less than
    ``min_rise`` (px) ``RISE_PX`` either side of it (a flat or doubled minimum), or where the
    minimum is on the search's edge along it but less than MIN_EDGE_DROP_PX below the
    unshifted distance (a slow trend of the scene, not a shift)."""
    search = mean.shape[0] // 2
    i, j = np.unravel_index(int(np.argmin(mean)), mean.shape)
    dy = dx = 0.0
    if 0 < i < mean.shape[0] - 1:
        dy = _vertex(mean[i - 1, j], mean[i, j], mean[i + 1, j])
    if 0 < j < mean.shape[1] - 1:
        dx = _vertex(mean[i, j - 1], mean[i, j], mean[i, j + 1])
    x = float(j - search + dx) if _rise(mean[i, :], j) >= min_rise else None
    y = float(i - search + dy) if _rise(mean[:, j], i) >= min_rise else None
    if mean[search, search] - mean[i, j] < MIN_EDGE_DROP_PX:
        if j in (0, mean.shape[1] - 1):
            x = None
        if i in (0, mean.shape[0] - 1):
            y = None
    return x, y


def located_share(grids: np.ndarray, counts: np.ndarray, resamples: int = RESAMPLES
                  ) -> tuple[float, float]:
    """How often (x, y) the pooled minimum is located when the samples' summed-distance grids
    (``grids``, one per sample, with their edge-pixel ``counts``) are drawn again with
    replacement; a draw with too few edge pixels locates neither axis. Seeded: the same grids
    give the same shares."""
    rng = np.random.default_rng(0)
    located = np.zeros(2)
    for _ in range(resamples):
        pick = rng.integers(0, len(grids), len(grids))
        count = counts[pick].sum()
        if count < MIN_EDGE_PIXELS:
            continue
        x, y = best_shift(grids[pick].sum(axis=0) / count)
        located += (x is not None, y is not None)
    return float(located[0] / resamples), float(located[1] / resamples)


def measure_alignment(rec_dir: Path, cam: str) -> Alignment | None:
    """The residual misalignment of ``cam`` in a released recording's samples; None where the
    recording has no samples with both ``depth`` and ``sae``."""
    files = sorted((Path(rec_dir)).glob(layout.sample_files_glob(cam)))
    if not files:
        return None
    pick = np.unique(np.linspace(0, len(files) - 1, min(MAX_SAMPLES, len(files))).round()
                     .astype(int))
    grids, counts = [], []
    for k in pick:
        with np.load(files[k]) as z:
            if "depth" not in z.files or "sae" not in z.files:
                continue
        s = load_sample(files[k], ["depth", "sae"])
        grid, n = distance_grid(s["depth"], s["sae"] >= RECENT)
        grids.append(grid)
        counts.append(n)
    if not grids:
        return None
    return pooled_alignment(np.array(grids), np.array(counts))


def pooled_alignment(grids: np.ndarray, counts: np.ndarray) -> Alignment:
    """The residual from the samples' summed-distance grids (``distance_grid``, one per
    sample) and their edge-pixel counts: the pooled minimum, on the axes it locates and the
    redrawn samples do too."""
    count, used = int(counts.sum()), len(grids)
    if count < MIN_EDGE_PIXELS:
        return Alignment(None, None, ("x", "y"), float("nan"), float("nan"), count, used)
    mean = grids.sum(axis=0) / count
    x, y = best_shift(mean)
    share_x, share_y = located_share(grids, counts)
    x = x if share_x >= MIN_LOCATED else None
    y = y if share_y >= MIN_LOCATED else None
    unmeasured = tuple(a for a, v in (("x", x), ("y", y)) if v is None)
    shift = None if x is None and y is None else (x or 0.0, y or 0.0)
    return Alignment(shift, None if shift is None else float(np.hypot(*shift)), unmeasured,
                     float(mean[SEARCH_PX, SEARCH_PX]), float(mean.min()), count, used)
