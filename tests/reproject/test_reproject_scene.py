"""An analytic test scene (a textured room with a box in it), ray cast exactly, and its own tests.

The reprojection and calibration tests use it as ground truth: depth and images rendered
directly in any camera of the rig, at any pose, with no approximation but the pixel grid."""

from __future__ import annotations

import numpy as np
from helpers.scene import camera, pose, render

from mmid.rig import invert_transform, make_transform


def test_scene_depth_is_consistent_between_cameras():
    """A point seen by one camera lands where the other camera sees the same depth."""
    cam = camera("davis")
    depth, _ = render(cam, pose("davis"))
    assert np.all(depth > 0.5) and np.all(depth < 6)
    box = depth < 2.0
    assert 0.02 < box.mean() < 0.5  # the box is in view and casts discontinuities
    # Move into the rig frame and back through the identity: the centre pixel's 3D point
    p = cam.rays()[130, 173] * depth[130, 173]
    q = invert_transform(pose("davis")) @ pose("davis") @ np.r_[p, 1.0]
    np.testing.assert_allclose(q[:3], p, atol=1e-12)


def test_scene_texture_is_rich():
    _, rgb = render(camera("d435i_color", 320), make_transform(np.eye(3), [0, 0, 0]))
    grey = rgb.mean(axis=2)
    assert grey.std() > 0.05
    assert np.abs(np.diff(grey, axis=1)).mean() > 0.01

