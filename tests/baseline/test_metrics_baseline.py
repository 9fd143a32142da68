"""The baseline's depth metrics against scikit-image and hand-computed cases."""

import math

import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from mmid.baseline.metrics import (
    depth_metrics,
    masked_ssim,
    mean_metrics,
    metric_names,
    ncc,
    normalize_depth,
)

D_MAX, MIN_D, CUTS = 10.0, 0.1, [2.0, 4.0, 8.0]


def _metrics(pred, gt):
    return depth_metrics(np.asarray(pred, np.float32), np.asarray(gt, np.float32), D_MAX, MIN_D,
                         CUTS)


def _scene(seed=0, shape=(24, 32)):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    gt = (1.0 + 6.0 * xx / shape[1] + 0.3 * rng.random(shape)).astype(np.float32)
    pred = (gt * (1 + 0.2 * rng.standard_normal(shape))).clip(0.2, 12).astype(np.float32)
    return pred, gt


@pytest.mark.parametrize("seed", [0, 1])
def test_ssim_and_psnr_match_scikit_image_on_fully_valid_maps(seed):
    pred, gt = _scene(seed)
    m = _metrics(pred, gt)
    # scikit-image computes in the input's float type; ours is float64 throughout.
    pn = normalize_depth(pred.astype(np.float64), D_MAX)
    gn = normalize_depth(gt.astype(np.float64), D_MAX)
    ref_ssim = structural_similarity(gn, pn, data_range=1.0, win_size=7)
    ref_psnr = peak_signal_noise_ratio(gn, pn, data_range=1.0)
    assert m["ssim"] == pytest.approx(ref_ssim, abs=1e-9)
    assert m["psnr"] == pytest.approx(ref_psnr, abs=1e-9)
    assert masked_ssim(pn, gn, np.ones(gt.shape, bool)) == pytest.approx(ref_ssim, abs=1e-9)


def test_hand_computed_constant_offset():
    gt = np.full((20, 20), 2.0)
    pred = np.full((20, 20), 2.5)
    m = _metrics(pred, gt)
    assert m["mse"] == pytest.approx(0.05 ** 2)
    assert m["rmse"] == pytest.approx(0.05)
    assert m["mae"] == pytest.approx(0.05)
    assert m["psnr"] == pytest.approx(10 * math.log10(1 / 0.0025))
    assert m["ssim"] < 1.0
    assert math.isnan(m["ncc"])  # both maps constant: undefined
    assert m["abs_rel"] == pytest.approx(0.25)
    assert m["sq_rel"] == pytest.approx(0.25 / 2.0)
    assert m["rmse_m"] == pytest.approx(0.5)
    assert m["rmse_log"] == pytest.approx(math.log(1.25), rel=1e-6)
    assert m["si_log"] == pytest.approx(0.0, abs=1e-6)  # a pure scale error is invariant
    assert m["delta1"] == 0.0  # ratio 1.25 is not below 1.25 ...
    assert m["delta2"] == 1.0  # ... but below 1.25^2
    assert m["avg_err_2m"] == pytest.approx(0.5)
    assert m["avg_err_8m"] == pytest.approx(0.5)


def test_identical_maps_are_perfect():
    _, gt = _scene(3)
    m = _metrics(gt, gt)
    assert m["mse"] == 0 and m["mae"] == 0 and m["abs_rel"] == 0
    assert m["ssim"] == pytest.approx(1.0)
    assert m["ncc"] == pytest.approx(1.0)
    assert m["delta1"] == 1.0 and m["psnr"] == math.inf


def test_si_log_and_cutoffs_by_hand():
    gt = np.array([[1.0, 1.0, 5.0, 5.0]])
    pred = np.array([[1.1, 1.1, 6.0, 6.0]])
    m = _metrics(pred, gt)
    r = np.log(pred) - np.log(gt)
    assert m["si_log"] == pytest.approx(np.mean(r ** 2) - np.mean(r) ** 2)
    assert m["avg_err_2m"] == pytest.approx(0.1)
    assert m["avg_err_4m"] == pytest.approx(0.1)
    assert m["avg_err_8m"] == pytest.approx(0.55)


def test_invalid_pixels_are_ignored():
    pred, gt = _scene(4)
    gt_holes = gt.copy()
    gt_holes[:, :16] = 0.0
    pred_garbage = pred.copy()
    pred_garbage[:, :16] = 9.0
    a = _metrics(pred_garbage, gt_holes)
    b = _metrics(pred[:, 16:], gt[:, 16:])
    for k in ("mse", "mae", "ncc", "abs_rel", "si_log", "delta1", "avg_err_8m"):
        assert a[k] == pytest.approx(b[k], rel=1e-9), k


def test_no_valid_pixel_gives_nan_not_a_number_made_up():
    m = _metrics(np.ones((8, 8)), np.zeros((8, 8)))
    assert all(math.isnan(v) for v in m.values())


def test_ncc_signs_and_invariance():
    a = np.random.default_rng(5).random(100)
    assert ncc(2 * a + 1, a) == pytest.approx(1.0)
    assert ncc(-a, a) == pytest.approx(-1.0)


def test_depth_beyond_d_max_is_clipped_for_normalized_and_excluded_from_metric_set():
    gt = np.array([[2.0, 20.0]])
    pred = np.array([[2.0, 10.0]])
    m = _metrics(pred, gt)
    assert m["mse"] == 0.0  # 20 m clips to d_max, as the prediction does
    assert m["abs_rel"] == 0.0  # the 20 m pixel lies outside [min_depth, d_max]


def test_prediction_is_clipped_to_min_depth_for_logs():
    m = _metrics(np.array([[0.0, -1.0]]), np.array([[0.1, 0.1]]))
    assert m["rmse_log"] == pytest.approx(0.0, abs=1e-6) and m["delta1"] == 1.0


def test_mean_metrics_skips_undefined_samples():
    rows = [{"a": 1.0}, {"a": math.nan}, {"a": 3.0}]
    assert mean_metrics(rows, ["a"]) == {"a": 2.0}
    assert math.isnan(mean_metrics([{"a": math.nan}], ["a"])["a"])


def test_metric_names_cover_cutoffs():
    names = metric_names([2.0, 4.5])
    assert names[-2:] == ["avg_err_2m", "avg_err_4.5m"]
    assert set(_metrics(*_scene(6))) == set(metric_names(CUTS))
