"""calibrate: extrinsics of the event cameras against the D435i, refined from the rig's prior.

The prior is the physical mounting in ``calibration/rig.yaml``. Refinement is a visual alignment
on several synchronized frame pairs, in two stages:

1. Coarse, per pair (homography): the D435i RGB frame is reprojected with its depth into the
   event camera at the prior pose (an undistorted pinhole view with the camera's K), so what
   is left between this *predicted* view and the observed one is mostly the rotation error,
   for which the two views are related by H = K R K^-1 whatever the depth. DAVIS: SIFT, ratio
   test, USAC_MAGSAC homography between predicted grey and the APS frame (ECC where features
   are too few); EVK4: a Euclidean ECC warp, on two pyramid levels, between the predicted
   event image and an event-count image of a short window around the RGB time. Each becomes
   a rotation (projected onto SO(3)); the chordal mean of the pairs that agree with the
   median starts stage 2.
2. Fine, joint over all pairs (depth-aware): the depth-lifted 3D points of the predicted view
   are moved by a correction (rotation about the camera centre by default; with
   ``estimate: pose`` also translation, under a Gaussian prior) and projected into the
   observed image; robust Gauss-Newton maximises the agreement of edge images (per-pair
   affine gain) coarse to fine over blur levels. The D435i gyro compensates the rig's
   rotation between the RGB frame and the APS frame, and predicts which edges fire events
   (rotational flow); the event lag is estimated with the extrinsics.

A correction larger than the configured bound, or one that does not improve the edge-alignment
score, is refused: the prior is kept and ``flag`` says why (with a warning in the log); the
``Verdict`` (its ``Refusal``) is the value code decides on.

``run_calibrate(ingest_dirs, sync_jsons, rig, out_json, figure_dir, options, cameras)`` writes
``work/calib/{session}/calibration.json`` (``mmid.formats.calibration_result``) and
``overlay_{cam}.png``; ``calibrate_camera`` is the fit of one camera on given pairs.
CLI: ``mmid calibrate --ingest DIR... --sync JSON... --out calibration.json``.

Modules: ``inputs`` (reading an ingest directory), ``pairing`` (frame pairs in time),
``images``, ``geometry`` (rotations, pinhole view), ``pairs`` (a pair rendered at a pose),
``coarse`` (homography / ECC), ``samples`` and ``fine`` (the joint alignment), ``choice``
(rotation-only or pose from held-out pairs, ``estimate: held_out``), ``scores``,
``acceptance`` (the quality gates), ``fit`` (one camera), ``figures``, ``options``, ``stage``.
"""

from __future__ import annotations

from mmid.calibrate.acceptance import Refusal, Verdict
from mmid.calibrate.fit import CameraFit, calibrate_camera, choose_estimate
from mmid.calibrate.options import DEFAULTS, EVENT_CAMERAS
from mmid.calibrate.pairs import Geometry, Pair
from mmid.calibrate.stage import run_calibrate

__all__ = ["DEFAULTS", "EVENT_CAMERAS", "CameraFit", "Geometry", "Pair", "Refusal", "Verdict",
           "calibrate_camera", "choose_estimate", "run_calibrate"]
