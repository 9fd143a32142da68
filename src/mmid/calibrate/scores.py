"""The refinement's figures of merit, before and after: the edge alignment (correlation of the
predicted and observed images) and the depth-edge distance (pixels), one number per camera."""

from __future__ import annotations

import cv2
import numpy as np

from mmid.calibrate.geometry import pinhole
from mmid.calibrate.images import depth_edges
from mmid.calibrate.pairs import Geometry, Pair, Prepared
from mmid.calibrate.samples import PairSamples, bilinear, inside_observed, pinhole_project
from mmid.reproject import DepthReprojector
from mmid.rig import CameraModel, make_transform


def _normalize(x: np.ndarray) -> np.ndarray:
    s = x.std()
    return (x - x.mean()) / (s if s > 0 else 1.0)


def alignment_score(samples: list[PairSamples], pin: CameraModel, rot: np.ndarray,
                    trans: np.ndarray, lag_rad: float = 0.0) -> float:
    """Mean over pairs of the correlation between prediction and observation after (R, t)."""
    scores = []
    for s in samples:
        q = (s.points @ rot.T + trans) @ s.motion(lag_rad).T
        u, v = pinhole_project(pin.K, q)
        inside = inside_observed(s, u, v, q)
        if inside.sum() < 50:
            continue
        b = bilinear(s.obs, u[inside], v[inside])
        scores.append(float(np.mean(_normalize(s.a[inside]) * _normalize(b))))
    return float(np.mean(scores)) if scores else float("nan")


def measured(scores: dict[str, float]) -> dict[str, float | None]:
    """Scores as the calibration document stores them: None where nothing could be measured
    (NaN: no pair had enough samples inside, or no depth edge met an observed one), since JSON
    has no NaN and a reader must not take it for a number."""
    return {k: (float(v) if np.isfinite(v) else None) for k, v in scores.items()}


def edge_distance_px(prepared: list[Prepared], geo: Geometry, pairs: list[Pair],
                     T_cam_ref: np.ndarray, cap_px: float = 5.0) -> float:  # noqa: N803
    """Mean distance (px, each capped at ``cap_px``) from reprojected depth edges to the
    nearest observed edge: the depth-edge reprojection error measurable without ground truth
    (silhouettes usually show as image edges, so it is a proxy, not the truth's figure).
    """
    pin = pinhole(geo.cam)
    dists = []
    for p, pair in zip(prepared, pairs, strict=True):
        t = make_transform(p.motion, np.zeros(3)) @ T_cam_ref
        depth = DepthReprojector(geo.depth_cam, pin, t @ geo.T_ref_depth)(pair.depth_m)
        e = depth_edges(depth) & p.obs_valid
        obs_edges = _observed_edges(p)
        if not e.any() or not obs_edges.any():
            continue
        dt = cv2.distanceTransform((~obs_edges).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        dists.append(np.minimum(dt[e], cap_px))
    if not dists:
        return float("nan")
    return float(np.mean(np.concatenate(dists)))


def _observed_edges(p: Prepared) -> np.ndarray:
    img = cv2.GaussianBlur(p.obs_grey, (0, 0), 1.0)
    e = cv2.Canny(img, 30, 90) > 0
    return e & p.obs_valid
