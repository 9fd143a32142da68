"""Fine alignment, joint over all pairs: robust Gauss-Newton for the correction of the prior
(and the event lag), coarse to fine over blur levels."""

from __future__ import annotations

import logging

import numpy as np

from mmid.calibrate.geometry import rotation_from_vector
from mmid.calibrate.pairs import Prepared
from mmid.calibrate.samples import (
    LevelSamples,
    bilinear,
    inside_observed,
    level_blur_px,
    pinhole_project,
)
from mmid.errors import CalibrationInputError
from mmid.rig import CameraModel, rotation_angle_deg

log = logging.getLogger(__name__)


def refine_fine(prepared: list[Prepared], pin: CameraModel, rot0: np.ndarray,
                options: dict, level_samples: LevelSamples | None = None,
                ) -> tuple[np.ndarray, np.ndarray, float, list[dict]]:
    """Joint robust Gauss-Newton over all pairs for the correction (R, t) of the prior, and
    for event pairs the event lag: returns (R, t, lag_rad, levels).

    The correction acts on points of the prior camera frame: p_true = R p_prior + t. Events
    fire once the log intensity has changed by the contrast threshold, so an event image
    shows edges a little behind where they are: past the middle of an edge's ramp, by a
    fraction of its width. That lag is a distance in the image, not a time (on mmid.synth
    about 0.5 px whether the camera turns at 0.6 or 1.5 rad/s), so it is one angle shared by
    all pairs along each pair's turn (M_k = exp(-omega_k dt_k + lag w_k), w_k the unit turn
    axis, lag > 0 when edges trail), kept apart from the rotation by the pairs' different
    turn directions, under a Gaussian prior of event_lag_prior_s at the pairs' median rate.
    ``level_samples`` (of ``prepared``) is where the samples of each level come from.
    """
    if level_samples is None:
        level_samples = LevelSamples(prepared, pin, int(options["max_points"]))
    estimate_t = options["estimate"] == "pose"
    rot, trans = rot0.copy(), np.zeros(3)
    nbase = 6 if estimate_t else 3
    rates = [float(np.linalg.norm(p.omega_cam)) for p in prepared
             if p.kind == "events" and p.omega_cam is not None]
    use_lag = float(options["event_lag_prior_s"]) > 0 and any(r > 0 for r in rates)
    npar = nbase + (1 if use_lag else 0)
    lag_sd = float(options["event_lag_prior_s"]) * (float(np.median(rates)) if rates else 0.0)
    lag = 0.0
    levels = []
    blur_fine = float(options["blur_px"][-1])
    for sigma0 in options["blur_px"]:
        sigma = level_blur_px(sigma0, pin)
        samples = level_samples(sigma)
        # the level is done once a step moves the image by a small fraction of its blur:
        # at the finest level step_tol_px, far below what the edges locate (converging
        # further took up to three times the iterations for no change in the result)
        tol_px = float(options["step_tol_px"]) * (float(sigma0) / blur_fine if blur_fine > 0
                                                  else 1.0)
        depths = [s.points[:, 2] for s in samples if len(s.points)]
        z_typ = float(np.median(np.concatenate(depths))) if depths else 1.0
        it = 0
        for it in range(int(options["iterations"])):  # noqa: B007 - reported below
            hess = np.zeros((npar + 2 * len(samples),) * 2)
            grad = np.zeros(npar + 2 * len(samples))
            sq, n_all = 0.0, 0
            for j, s in enumerate(samples):
                m = s.motion(lag)
                q = (s.points @ rot.T + trans) @ m.T
                u, v = pinhole_project(pin.K, q)
                ok = inside_observed(s, u, v, q)
                if ok.sum() < 50:
                    continue
                q, u, v = q[ok], u[ok], v[ok]
                bg = bilinear(s.field, u, v)
                b = bg[:, 0]
                a = s.a[ok]
                mu_a, sd_a = a.mean(), a.std() or 1.0
                mu_b, sd_b = b.mean(), b.std() or 1.0
                an = (a - mu_a) / sd_a
                bn = (b - mu_b) / sd_b
                gxs = bg[:, 1] / sd_b
                gys = bg[:, 2] / sd_b
                # d(u, v)/d(rotation, translation) for a left perturbation of the points
                x, y, z = q[:, 0], q[:, 1], q[:, 2]
                fx, fy = pin.K[0, 0], pin.K[1, 1]
                du = np.stack([-fx * x * y / z**2, fx * (1 + x**2 / z**2), -fx * y / z,
                               fx / z, np.zeros_like(z), -fx * x / z**2], 1)
                dv = np.stack([-fy * (1 + y**2 / z**2), fy * x * y / z**2, fy * x / z,
                               np.zeros_like(z), fy / z, -fy * y / z**2], 1)
                jf = gxs[:, None] * du[:, :nbase] + gys[:, None] * dv[:, :nbase]
                jg = np.zeros((jf.shape[0], npar))
                # the correction acts before the pair's motion M: M exp(d) = exp(M d) M
                jg[:, :3] = jf[:, :3] @ m
                if estimate_t:
                    jg[:, 3:6] = jf[:, 3:6] @ m
                if use_lag and s.lagged and s.omega is not None:
                    # d/d(lag) of exp(axis lag) q: a left rotation about the lag axis
                    jg[:, nbase] = jf[:, :3] @ s.lag_axis()
                # residual: gain * an + bias - bn, the gain at its least-squares value (the
                # correlation); Jacobian wrt (xi, gain, bias) so the step projects them out
                gain = float(np.clip(np.mean(an * bn), 0.05, 1.0))
                r = gain * an - bn
                mad = np.median(np.abs(r)) * 1.4826 + 1e-9
                c = 1.345 * mad
                wgt = np.minimum(1.0, c / np.maximum(np.abs(r), 1e-12))
                # the pair's rows touch the shared parameters and its own gain and bias
                # only: its block of the normal equations, scattered into place
                jac = np.empty((r.size, npar + 2))
                jac[:, :npar] = -jg
                jac[:, npar] = an
                jac[:, npar + 1] = 1.0
                cols = np.r_[:npar, npar + 2 * j, npar + 2 * j + 1]
                hess[np.ix_(cols, cols)] += jac.T @ (jac * wgt[:, None])
                grad[cols] += jac.T @ (wgt * r)
                sq += float(np.sum(wgt * r * r))
                n_all += r.size
            if n_all == 0:
                raise CalibrationInputError(
                    "no predicted pixel lands in the observed images ("
                    + "; ".join(p.where for p in prepared) + ")")
            s2 = sq / n_all
            if estimate_t:
                prior = s2 / float(options["translation_prior_m"]) ** 2
                hess[3:6, 3:6] += np.eye(3) * prior
                grad[3:6] += prior * trans
            if use_lag:
                prior = s2 / lag_sd ** 2
                hess[nbase, nbase] += prior
                grad[nbase] += prior * lag
            hess[np.diag_indices_from(hess)] += 1e-9
            step = -np.linalg.solve(hess, grad)
            dr = rotation_from_vector(step[:3])
            rot = dr @ rot
            trans = dr @ trans + (step[3:6] if estimate_t else 0.0)
            if use_lag:
                lag += float(step[nbase])
            log.debug("blur %.1f px, iteration %d: step %.2e rad, %.2e m, lag %.2e rad",
                      sigma, it + 1, np.linalg.norm(step[:3]),
                      np.linalg.norm(step[3:6]) if estimate_t else 0.0,
                      step[nbase] if use_lag else 0.0)
            # the lag is an image angle too: its step moves the event pairs' edges
            moved_px = pin.K[0, 0] * max(np.linalg.norm(step[:3]),
                                         np.linalg.norm(step[3:6]) / z_typ if estimate_t else 0.0,
                                         abs(float(step[nbase])) if use_lag else 0.0)
            if moved_px < tol_px:
                break
        levels.append({"blur_px": sigma, "iterations": it + 1,
                       "rotation_deg": rotation_angle_deg(rot),
                       "translation_m": float(np.linalg.norm(trans)),
                       "event_lag_px": lag * pin.K[0, 0]})
    return rot, trans, lag, levels
