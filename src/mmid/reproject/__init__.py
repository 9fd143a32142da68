"""Reproject: D435i depth (and RGB) into each event camera's frame at each depth timestamp.

Depth is splatted forward through a z-buffer (the nearest surface wins, holes stay invalid);
RGB is sampled backwards from the reprojected depth, unless the colour camera sees a nearer
surface. Modules:

- ``geometry``: per-camera undistorted rays as planes, the radius where distortion holds;
- ``kernels``: the numba splat and RGB-map kernels;
- ``reprojectors``: ``DepthReprojector``, ``RgbReprojector`` (set up once per camera pair,
  called per frame; calibration uses them too) and the one-shot functions;
- ``stage``: ``run_reproject`` for one recording, writing the aligned directory
  (``mmid.formats.aligned_layout``);
- ``figures``: the valid-density QA figure.
"""

from mmid.reproject.reprojectors import (
    DepthReprojector,
    RgbReprojector,
    reproject_depth,
    reproject_depth_numpy,
    reproject_rgb,
)
from mmid.reproject.stage import DEFAULTS, run_reproject

__all__ = ["DEFAULTS", "DepthReprojector", "RgbReprojector",
           "reproject_depth", "reproject_depth_numpy", "reproject_rgb", "run_reproject"]
