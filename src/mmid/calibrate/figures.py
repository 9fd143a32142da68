"""The overlay figure of a camera's calibration: the D435i's depth edges at the prior and at the
result, in red over the observation, with the before/after scores and the flag."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mmid import drawing
from mmid.calibrate.acceptance import Verdict
from mmid.calibrate.geometry import pinhole
from mmid.calibrate.pairs import Geometry, Pair, Prepared
from mmid.reproject import DepthReprojector


def overlay_edges(depth: np.ndarray, rel: float = 0.2) -> np.ndarray:
    """Depth discontinuities for a figure: a relative jump within a 7x7 window, so a band of
    stereo dropouts along the edge (the D435i leaves them) does not hide it."""
    valid = depth > 0
    big = np.where(valid, depth, 0).astype(np.float32)
    small = np.where(valid, depth, 1e6).astype(np.float32)  # holes never the minimum
    k = np.ones((7, 7), np.uint8)
    hi = cv2.dilate(big, k)
    lo = cv2.erode(small, k)
    lo = np.where(lo < 1e6, lo, 0)
    return valid & (lo > 0) & (hi - lo > rel * lo) & (depth <= lo * (1 + rel / 2))


_OVERLAY_WIDTH = 480  # pixels per panel
_RED = (230, 38, 38)


def overlay_panel(obs_grey: np.ndarray, edges: np.ndarray, width: int) -> np.ndarray:
    """The observation in grey with ``edges`` in red, RGB uint8, scaled to ``width``: an
    output pixel is red where any edge pixel falls in it, so thin edges survive shrinking."""
    grey = drawing.resized(obs_grey, width)
    red = drawing.resized(edges.astype(np.uint8) * 255, width) > 0
    rgb = np.repeat(grey[..., None], 3, axis=2)
    rgb[red] = _RED
    return rgb


def _score(value: float | None, spec: str) -> str:
    """A stored score for the figure: "n/a" where nothing could be measured (None)."""
    return "n/a" if value is None else format(value, spec)


def overlay_figure(path: Path, cam: str, entry: dict, verdict: Verdict, geo: Geometry,
                   pairs: list[Pair], prepared: list[Prepared]) -> None:
    """Depth edges at the prior and at the result over the first pair's observation, a PNG
    (drawn with OpenCV: matplotlib's import alone cost a fifth of a native-resolution fit).

    ``entry`` is the camera's calibration entry (its transforms and before/after scores),
    ``prepared`` its pairs as rendered at the prior (none where it had no pairs).
    """
    pin = pinhole(geo.cam)
    T_after = np.asarray(entry["T_cam_ref"])  # noqa: N806
    titles = (("before (prior)", np.asarray(entry["T_cam_ref_prior"]), "before"),
              ("after" if verdict.refined else "after (refused: prior kept)", T_after, "after"))
    panels = []
    for title, t, key in titles:
        if prepared:
            p, pair = prepared[0], pairs[0]
            d = DepthReprojector(geo.depth_cam, pin, t @ geo.T_ref_depth)(pair.depth_m)
            img = overlay_panel(p.obs_grey, overlay_edges(d), _OVERLAY_WIDTH)
        else:
            img = np.full((round(geo.cam.height * _OVERLAY_WIDTH / geo.cam.width),
                           _OVERLAY_WIDTH, 3), 255, np.uint8)
        vals = entry.get(key) or {}
        panels.append(np.vstack([
            drawing.text_bar(_OVERLAY_WIDTH, f"{cam} {title}"),
            drawing.text_bar(_OVERLAY_WIDTH, "edge alignment "
                             f"{_score(vals.get('edge_alignment'), '.3f')}, edge distance "
                             f"{_score(vals.get('edge_distance_px'), '.2f')} px", 20, 0.4),
            img]))
    body = drawing.side_by_side(panels)
    head = drawing.text_lines(body.shape[1], verdict.flag or "red: depth edges (D435i depth "
                              "reprojected) over the "
                              f"{'APS frame' if cam == 'davis' else 'event image'}, undistorted",
                              20, 0.4, (176, 0, 0) if verdict.flag else drawing.BLACK)
    drawing.write_png(path, np.vstack([head, body]))
