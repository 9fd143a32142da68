"""Rotation-only or pose, chosen by the pairs themselves (``estimate_by_camera: {evk4:
held_out}``): each fit on some of the frame pairs, scored on the ones it did not see.

Why: whether a camera's images pin its translation depends on the recording as much as on the
camera. A fit that explains held-out pairs better has found the mounting rather than the
noise; the score on the pairs it was fitted on would always prefer pose, which has three more
parameters. Measured (benchmarks/history/calibrate.md), the EVK4 at 320x180 with `pairs: 12`:
on 27 teleoperated 10.7-s rows (translations off by up to 1 cm) it took pose on 17 and brought
the median rotation error from rotation-only's 0.124 deg (8 pairs) to 0.072, the worst from
0.267 to 0.232; on the demo's six 5-s walks it chose the better of the two every time. With
8 pairs (folds of four) it did worse (worst 0.650 deg). What it cannot see is an error every
pair shares: on a straight walk of 0.6-3 s with the translation exact it takes pose, 0.11-0.24
deg off where rotation-only is 0.02-0.04, because the events of the walk's own translation
(the prediction models the gyro's rotational flow alone) trail the edges by depth, as a
mounting translation would. Hence opt-in, not the default. It costs five fits for one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mmid.calibrate.fine import refine_fine
from mmid.calibrate.geometry import robust_rotation_mean
from mmid.calibrate.pairs import Prepared
from mmid.calibrate.samples import LevelSamples
from mmid.calibrate.scores import alignment_score
from mmid.rig import CameraModel

ESTIMATES = ("rotation", "pose")
FOLDS = 2
MIN_PAIRS_A_FOLD = 2

# refine_fine's shape: (prepared pairs, camera, starting rotation, options) -> (R, t, lag, levels)
Fit = Callable[[list[Prepared], CameraModel, np.ndarray, dict],
               tuple[np.ndarray, np.ndarray, float, list[dict]]]


def folds(n_pairs: int, n_folds: int = FOLDS) -> list[list[int]]:
    """The pairs (indices, in time order) interleaved into ``n_folds`` folds, so each fold
    spans the whole recording."""
    return [list(range(k, n_pairs, n_folds)) for k in range(n_folds)]


def held_out_scores(prepared: list[Prepared], coarse: list[np.ndarray | None],
                    pin: CameraModel, options: dict, sigma_px: float,
                    fit: Fit = refine_fine) -> dict[str, float] | None:
    """Each estimate's mean alignment score on the folds it was not fitted on (``sigma_px``:
    the finest level's blur), over the folds both estimates could score; None where a fold
    would hold fewer than two pairs, or no fold was scored by both.

    ``coarse`` is each pair's coarse rotation (None where it had none); a fold's fit starts
    from the robust mean of its own training pairs', as the whole fit does.
    """
    parts = folds(len(prepared), FOLDS)
    if min(len(p) for p in parts) < MIN_PAIRS_A_FOLD:
        return None
    fold_scores: dict[str, list[float]] = {e: [] for e in ESTIMATES}
    for k, fold in enumerate(parts):
        # the fold's start and its held-out samples are the same for both estimates
        train = [i for j, f in enumerate(parts) if j != k for i in f]
        starts = [coarse[i] for i in train if coarse[i] is not None]
        rot0 = robust_rotation_mean(starts)[0] if starts else np.eye(3)
        unseen = LevelSamples([prepared[i] for i in fold], pin, int(options["max_points"]))
        for est in ESTIMATES:
            rot, trans, lag, _ = fit([prepared[i] for i in train], pin, rot0,
                                     {**options, "estimate": est})
            fold_scores[est].append(alignment_score(unseen(sigma_px), pin, rot, trans,
                                                    lag_rad=lag))
    # a fold one estimate could not score (too few points inside) says nothing of the other:
    # compared on the same folds, or not at all
    both = np.all(np.isfinite([fold_scores[e] for e in ESTIMATES]), axis=0)
    if not both.any():
        return None
    return {e: float(np.mean(np.asarray(fold_scores[e])[both])) for e in ESTIMATES}


def choose(scores: dict[str, float] | None) -> str:
    """Pose where it scores higher on the held-out pairs; rotation-only otherwise (a tie, too
    few pairs to hold any out, nothing scored): the fewer parameters unless the data ask for
    more. There is no margin: the right choices on the benchmark rows won by 0.0003-0.007."""
    if scores is None or not scores["pose"] > scores["rotation"]:
        return "rotation"
    return "pose"
