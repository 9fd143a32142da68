"""The whole estimate for one camera: coarse rotations per pair, the joint fine alignment, the
before/after scores and the quality gates that accept the result or keep the prior."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from mmid.calibrate.acceptance import Verdict, judge_refinement, too_few_pairs
from mmid.calibrate.choice import choose, held_out_scores
from mmid.calibrate.coarse import coarse_rotation
from mmid.calibrate.fine import refine_fine
from mmid.calibrate.geometry import pinhole, robust_rotation_mean
from mmid.calibrate.options import DEFAULTS, estimate_of
from mmid.calibrate.pairs import Geometry, Pair, Prepared, prepare_pair
from mmid.calibrate.samples import LevelSamples, level_blur_px
from mmid.calibrate.scores import alignment_score, edge_distance_px, measured
from mmid.rig import make_transform, rotation_angle_deg

log = logging.getLogger(__name__)

HELD_OUT = "held_out"  # rotation or pose, as the pairs held out of each fit say


@dataclass
class CameraFit:
    """One camera's calibration: its calibration.json entry (without intrinsics), the gates'
    verdict, and the pairs as rendered at the prior (for the overlay figure)."""

    entry: dict
    verdict: Verdict
    prepared: list[Prepared]


def choose_estimate(estimate: str, focal_px: float, pose_min_focal_px: float) -> str:
    """``pose``, ``rotation`` or ``HELD_OUT`` (chosen by the pairs, ``mmid.calibrate.choice``);
    ``auto`` is pose where the camera's focal length (pixels) reaches ``pose_min_focal_px``,
    rotation below it.

    Why: a translation error of the mounting shows as parallax of about f * dt / z between
    near and far structure, and only where that is well above what the event image locates
    (a fraction of a pixel) does the pose fit find the translation instead of absorbing model
    error into it. Measured on the four demo rows (benchmarks/history/calibrate.md): the EVK4
    at f = 250 px (320x180) is worse in pose (0.07-0.27 deg) than rotation-only (0.09-0.18);
    at its native f = 1000 px pose reaches 0.017-0.077 deg, rotation-only 0.054-0.149.
    """
    if estimate == "auto":
        return "pose" if focal_px >= pose_min_focal_px else "rotation"
    return estimate


def calibrate_camera(pairs: list[Pair], geo: Geometry, T_prior: np.ndarray,  # noqa: N803
                     options: dict, name: str = "camera") -> CameraFit:
    """Refine ``T_cam_ref`` from the prior on ``pairs``; the prior is kept (and flagged) when
    there is too little evidence or the result is refused (``CameraFit.verdict`` says which).
    """
    opts = {**DEFAULTS, **options}
    pin = pinhole(geo.cam)
    mode = choose_estimate(estimate_of(opts, name), float(pin.K[0, 0]),
                           float(opts["pose_min_focal_px"]))
    # rotation-only until held-out pairs ask for pose (and where too few to hold any out)
    opts["estimate"] = "rotation" if mode == HELD_OUT else mode
    prepared = [prepare_pair(p, geo, T_prior) for p in pairs]
    entry: dict = {"T_cam_ref_prior": T_prior.tolist(), "refined": False, "flag": None,
                   "estimate": opts["estimate"], "pairs": []}
    coarse_by_pair = []
    for p in prepared:
        r, why = coarse_rotation(p, pin.K)
        entry["pairs"].append({"where": p.where, "coarse": why,
                               "coarse_rotation_deg": None if r is None
                               else rotation_angle_deg(r)})
        coarse_by_pair.append(r)
    coarse = [r for r in coarse_by_pair if r is not None]
    sigma_fine = level_blur_px(opts["blur_px"][-1], pin)
    level_samples = LevelSamples(prepared, pin, int(opts["max_points"]))

    def prior_scores() -> dict:
        # scored after the refinement where there is one: it leaves the finest level's
        # samples memoised
        return {"edge_alignment": alignment_score(level_samples(sigma_fine), pin, np.eye(3),
                                                  np.zeros(3)),
                "edge_distance_px": edge_distance_px(prepared, geo, pairs, T_prior)}

    result_T = T_prior  # noqa: N806
    if mode == HELD_OUT:
        entry["estimate_held_out"] = None  # until there are pairs enough to hold some out
    verdict = too_few_pairs(len(pairs), opts)
    if verdict is not None:
        before = prior_scores()
        entry["before"] = measured(before)
    else:
        if mode == HELD_OUT:
            scores = held_out_scores(prepared, coarse_by_pair, pin, opts, sigma_fine)
            opts["estimate"] = entry["estimate"] = choose(scores)
            entry["estimate_held_out"] = None if scores is None else measured(scores)
        if coarse:
            rot0, keep = robust_rotation_mean(coarse)
            entry["coarse_pairs_agreeing"] = int(sum(keep))
        else:
            rot0 = np.eye(3)
            entry["coarse_pairs_agreeing"] = 0
        entry["coarse_rotation_deg"] = rotation_angle_deg(rot0)
        rot, trans, lag, levels = refine_fine(prepared, pin, rot0, opts, level_samples)
        before = prior_scores()
        entry["before"] = measured(before)
        entry["levels"] = levels
        entry["event_lag_px"] = lag * pin.K[0, 0]
        # the same lag as a time at the event pairs' median rate (0 without event pairs)
        rates = [np.linalg.norm(p.omega_cam) for p in prepared
                 if p.kind == "events" and p.omega_cam is not None]
        entry["event_lag_us"] = lag / float(np.median(rates)) * 1e6 if lag and rates else 0.0
        corr = make_transform(rot, trans)
        cand = corr @ T_prior
        after = {"edge_alignment": alignment_score(level_samples(sigma_fine), pin, rot, trans,
                                                   lag_rad=lag),
                 "edge_distance_px": edge_distance_px(prepared, geo, pairs, cand)}
        entry["candidate"] = measured(after)
        entry["correction_rotation_deg"] = rotation_angle_deg(rot)
        entry["correction_translation_m"] = float(np.linalg.norm(trans))
        verdict = judge_refinement(rotation_angle_deg(rot), float(np.linalg.norm(trans)),
                                   before["edge_alignment"], after["edge_alignment"], opts)
        if verdict.refined:
            result_T = cand  # noqa: N806
            entry["refined"] = True
    entry["method"] = ("homography (coarse) + depth-aware photometric alignment "
                       f"({opts['estimate']})")
    entry["flag"] = verdict.flag
    if not verdict.refined:
        log.warning("%s: %s", name, verdict.flag)
        entry["after"] = entry["before"]
    else:
        entry["after"] = entry["candidate"]
        log.info("%s: refined by %.3f deg, %.1f mm; edge alignment %.4f -> %.4f, edge distance "
                 "%.2f -> %.2f px", name, entry["correction_rotation_deg"],
                 1000 * entry["correction_translation_m"], before["edge_alignment"],
                 after["edge_alignment"], before["edge_distance_px"], after["edge_distance_px"])
    entry["T_cam_ref"] = np.asarray(result_T).tolist()
    return CameraFit(entry, verdict, prepared)
