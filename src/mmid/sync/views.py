"""The part of the scene both event cameras see, for the EVK4's event-rate route.

The route correlates the two cameras' event rates, which move together only as far as the two
cameras watch the same things. The DAVIS346 sees 68 x 54 deg, the EVK4 65 x 40 deg: the
DAVIS's extra floor and ceiling, and whatever enters one field of view before the other during
a pan, add rate features the other camera never has, and pull the correlation's peak off the
true offset by hundreds of microseconds (on the demo's six rows: 206-874 us with every event,
8-545 us with the shared view only, benchmarks/history/sync.md). So each camera's events are
kept where its pixel's ray, turned by the rig's mounting (``calibration/rig.yaml``, before any
refinement: a degree off moves the border by a few pixels), lands inside the other camera's
image. Rays are taken at infinity (the cameras are centimetres apart), so the view is a fixed
mask per camera, computed once.
"""

from __future__ import annotations

import numpy as np

from mmid.errors import ConfigError
from mmid.rig import CameraModel, Rig

EVENT_CAMERAS = ("davis", "evk4")


def seen_by(a: CameraModel, b: CameraModel, rot_b_a: np.ndarray) -> np.ndarray:
    """(a.height, a.width) bool: the pixels of ``a`` whose ray, turned into ``b``'s frame by
    ``rot_b_a``, lands inside ``b``'s image."""
    rays = a.rays().reshape(-1, 3) @ np.asarray(rot_b_a, dtype=np.float64).T
    ahead = rays[:, 2] > 1e-6
    with np.errstate(divide="ignore", invalid="ignore"):
        xn, yn = rays[:, 0] / rays[:, 2], rays[:, 1] / rays[:, 2]
    inside_lens = ahead & (xn * xn + yn * yn <= b.border_radius2())
    uv, _ = b.project(np.where(inside_lens[:, None], rays, np.array([0.0, 0.0, 1.0])))
    u, v = uv[:, 0], uv[:, 1]
    inside = inside_lens & (u >= -0.5) & (u < b.width - 0.5) & (v >= -0.5) & (v < b.height - 0.5)
    return inside.reshape(a.height, a.width)


def shared_views(rig: Rig, sizes: dict[str, tuple[int, int]]) -> dict[str, np.ndarray]:
    """Per event camera, at its recorded (width, height) in ``sizes``, the pixels whose ray
    the other camera sees too (the rig's mounting)."""
    missing = [c for c in EVENT_CAMERAS if c not in rig.cameras]
    if missing:
        raise ConfigError(f"the rig has no camera {', '.join(missing)}: the event-rate route "
                          "needs both event cameras' mounting (or sync.event_rate_view: whole)")
    cams = {c: rig.cameras[c].scaled(*sizes[c]) for c in EVENT_CAMERAS}
    a, b = EVENT_CAMERAS
    return {a: seen_by(cams[a], cams[b], rig.T_a_b(b, a)[:3, :3]),
            b: seen_by(cams[b], cams[a], rig.T_a_b(a, b)[:3, :3])}
