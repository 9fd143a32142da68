"""Extrinsic refinement on the analytic scene: accuracy, refusal, the written calibration."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from helpers.scene import RIG, SIZES, camera, pose, render

from mmid.calibrate import Geometry, Pair, Refusal, calibrate_camera, choose_estimate
from mmid.calibrate.choice import choose, folds, held_out_scores
from mmid.calibrate.fit import HELD_OUT
from mmid.calibrate.geometry import homography_to_rotation, rotation_from_vector
from mmid.calibrate.images import depth_edges, grey
from mmid.calibrate.samples import top_indices
from mmid.rig import invert_transform, make_transform, rotation_angle_deg, rotation_from_rpy_deg

PERTURB = {
    "davis": make_transform(rotation_from_rpy_deg([1.3, -1.1, 0.9]), [0.004, -0.003, 0.003]),
    "evk4": make_transform(rotation_from_rpy_deg([-0.9, 1.2, -1.0]), [-0.003, 0.004, -0.002]),
}


# enough for a refusal to show, not for accuracy
CHEAP = {"blur_px": [3.0], "iterations": 4, "max_points": 3000}


def _pairs(name: str, n: int, seed: int) -> tuple[list[Pair], list[np.ndarray]]:
    rng = np.random.default_rng(seed)
    dcam, ccam, cam = camera("d435i_depth", 320), camera("d435i_color", 480), camera(
        name, SIZES[name])
    t_true = RIG.T_rig_sensor(name) @ PERTURB[name]
    pairs, depths = [], []
    for k in range(n):
        tw = make_transform(rotation_from_rpy_deg(rng.uniform(-8, 8, 3)),
                            rng.uniform(-0.25, 0.25, 3))
        d, _ = render(dcam, tw @ pose("d435i_depth"))
        _, rgb = render(ccam, tw @ pose("d435i_color"))
        if name == "davis":
            _, g = render(cam, tw @ t_true)
            obs, kind = grey(g * 255), "grey"
        else:
            dt = make_transform(rotation_from_rpy_deg([0.0, 0.12, 0.04]), [0.002, 0.0, 0.0])
            _, g0 = render(cam, tw @ invert_transform(dt) @ t_true)
            _, g1 = render(cam, tw @ dt @ t_true)
            obs, kind = np.floor(np.abs(np.log(grey(g1)) - np.log(grey(g0))) / 0.1), "events"
        pairs.append(Pair(d.astype(np.float32), (rgb * 255 + 0.5).astype(np.uint8),
                          obs.astype(np.float32), kind, f"pair {k}"))
        depths.append(d)
    return pairs, depths


def depth_edge_error_px(name: str, depths: list[np.ndarray], t_est: np.ndarray,
                        t_true: np.ndarray) -> float:
    """Mean pixel distance between depth-edge points projected with the estimate and truth."""
    dcam, cam = camera("d435i_depth", 320), camera(name, SIZES[name])
    errs = []
    for d in depths:
        iv, iu = np.nonzero(depth_edges(d))
        p = dcam.rays()[iv, iu] * d[iv, iu, None]
        p_ref = p @ pose("d435i_depth")[:3, :3].T + pose("d435i_depth")[:3, 3]
        a, _ = cam.project(p_ref @ t_est[:3, :3].T + t_est[:3, 3])
        b, _ = cam.project(p_ref @ t_true[:3, :3].T + t_true[:3, 3])
        inside = (b[:, 0] >= 0) & (b[:, 0] < cam.width) & (b[:, 1] >= 0) & (b[:, 1] < cam.height)
        errs.append(np.linalg.norm(a - b, axis=1)[inside])
    return float(np.mean(np.concatenate(errs)))


def _geometry(name: str) -> Geometry:
    return Geometry(camera("d435i_depth", 320), camera("d435i_color", 480),
                    camera(name, SIZES[name]), pose("d435i_depth"))


def test_homography_to_rotation_inverts_k2_r_k1inv():
    r = rotation_from_vector([0.02, -0.03, 0.01])
    k1 = np.array([[255.0, 0, 172.5], [0, 255.0, 129.5], [0, 0, 1]])
    k2 = np.array([[250.0, 0, 159.5], [0, 251.0, 89.5], [0, 0, 1]])
    h = -3.7 * k2 @ r @ np.linalg.inv(k1)
    np.testing.assert_allclose(homography_to_rotation(h, k1, k2), r, atol=1e-12)
    noisy = h + 1e-4 * np.random.default_rng(0).standard_normal((3, 3)) * np.abs(h)
    rn = homography_to_rotation(noisy, k1, k2)
    np.testing.assert_allclose(rn @ rn.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rn) == pytest.approx(1.0)


@pytest.mark.parametrize(("name", "max_edge_px"), [("davis", 0.5), ("evk4", 1.0)])
def test_refinement_recovers_a_two_degree_perturbation(name, max_edge_px):
    pairs, depths = _pairs(name, 3, seed=11)
    prior = invert_transform(RIG.T_rig_sensor(name))
    truth = invert_transform(RIG.T_rig_sensor(name) @ PERTURB[name])
    assert rotation_angle_deg(prior[:3, :3] @ truth[:3, :3].T) > 1.5
    # translation matters at this scene's depths: the pose estimate, not rotation only
    fit = calibrate_camera(pairs, _geometry(name), prior,
                           {"estimate": "pose"}, name)
    entry = fit.entry
    assert fit.verdict.refined and fit.verdict.refusal is None
    assert entry["refined"] and entry["flag"] is None and entry["estimate"] == "pose"
    est = np.asarray(entry["T_cam_ref"])
    assert rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T) <= 0.1
    assert depth_edge_error_px(name, depths, est, truth) <= max_edge_px
    assert depth_edge_error_px(name, depths, prior, truth) > 3 * max_edge_px
    assert entry["after"]["edge_alignment"] > entry["before"]["edge_alignment"]
    assert entry["after"]["edge_distance_px"] < entry["before"]["edge_distance_px"]


def test_auto_estimates_the_pose_from_a_focal_length_up():
    assert choose_estimate("auto", 1000.0, 500.0) == "pose"  # the EVK4 at 1280x720
    assert choose_estimate("auto", 500.0, 500.0) == "pose"
    assert choose_estimate("auto", 250.0, 500.0) == "rotation"  # the demo's 320x180
    assert choose_estimate("held_out", 1000.0, 500.0) == HELD_OUT
    assert choose_estimate("rotation", 1000.0, 500.0) == "rotation"
    assert choose_estimate("pose", 250.0, 500.0) == "pose"
    pairs, _ = _pairs("evk4", 2, seed=3)
    prior = invert_transform(RIG.T_rig_sensor("evk4"))
    focal = _geometry("evk4").cam.K[0, 0]
    for bound, want in ((focal, "pose"), (focal + 1, "rotation")):
        entry = calibrate_camera(pairs, _geometry("evk4"), prior,
                                 {**CHEAP, "pose_min_focal_px": bound}, "evk4").entry
        assert entry["estimate"] == want and f"({want})" in entry["method"]
        assert "estimate_held_out" not in entry
    # two pairs are too few to hold any out: rotation-only, and no scores
    entry = calibrate_camera(pairs, _geometry("evk4"), prior,
                             {**CHEAP, "estimate_by_camera": {"evk4": "held_out"}}, "evk4").entry
    assert entry["estimate"] == "rotation" and entry["estimate_held_out"] is None


def test_estimate_applies_to_every_camera_its_per_camera_entry_does_not_name():
    from mmid.calibrate.options import estimate_of, resolve_options

    defaults = resolve_options({})
    assert [estimate_of(defaults, c) for c in ("davis", "evk4")] == ["pose", "auto"]
    pose = resolve_options({"estimate": "pose"})
    assert [estimate_of(pose, c) for c in ("davis", "evk4")] == ["pose", "pose"]
    rot = resolve_options({"estimate": "rotation"})
    assert [estimate_of(rot, c) for c in ("davis", "evk4")] == ["rotation", "rotation"]
    # a per-camera entry leaves the other camera as it was: its own default, or `estimate`
    evk4 = resolve_options({"estimate_by_camera": {"evk4": "held_out"}})
    assert [estimate_of(evk4, c) for c in ("davis", "evk4")] == ["pose", "held_out"]
    both = resolve_options({"estimate": "rotation", "estimate_by_camera": {"evk4": "pose"}})
    assert [estimate_of(both, c) for c in ("davis", "evk4")] == ["rotation", "pose"]
    # and the config as loaded (the schema's defaults filled in) says the same
    from mmid.config import config_schema, validate

    loaded = validate({"calibrate": {"estimate": "rotation"}}, config_schema(), "config")
    assert estimate_of(loaded["calibrate"], "davis") == "rotation"


def test_folds_interleave_the_pairs_so_each_spans_the_recording():
    assert folds(7, 2) == [[0, 2, 4, 6], [1, 3, 5]]
    assert folds(6, 3) == [[0, 3], [1, 4], [2, 5]]


def test_held_out_fits_never_see_the_pairs_they_are_scored_on(monkeypatch):
    """Each fold's fit starts from its own training pairs' coarse rotations, is scored on the
    other fold alone, and the estimates are compared on the folds both could score."""
    import mmid.calibrate.choice as choice
    from mmid.calibrate.geometry import robust_rotation_mean

    prepared = [f"pair {i}" for i in range(5)]  # the fit and the scores below are stand-ins
    coarse = [rotation_from_vector([0.01 * i, 0.0, 0.0]) for i in range(5)]
    coarse[2] = None  # a pair without a coarse rotation
    fitted = []

    def fit(train, pin_, rot0, opts):
        idx = [prepared.index(p) for p in train]
        starts = [coarse[i] for i in idx if coarse[i] is not None]
        np.testing.assert_allclose(rot0, robust_rotation_mean(starts)[0])
        fitted.append((opts["estimate"], idx))
        # what was fitted, carried to the score through the translation
        return rot0, np.array([len(fitted) - 1.0, 0.0, 0.0]), 0.0, []

    class Unseen:  # LevelSamples of the held-out fold: hands its pairs to the score
        def __init__(self, pairs, pin_, max_points):
            self.pairs = pairs

        def __call__(self, sigma):
            return self.pairs

    # pose cannot score fold 0; on fold 1 rotation-only is the better one
    table = {("rotation", 0): 0.30, ("rotation", 1): 0.50, ("pose", 0): float("nan"),
             ("pose", 1): 0.45}
    scored = []

    def score(pairs, pin_, rot, trans, lag_rad=0.0):
        est, train = fitted[int(trans[0])]
        fold = sorted(prepared.index(p) for p in pairs)
        scored.append((est, train, fold))
        return table[(est, 0 if fold == [0, 2, 4] else 1)]

    monkeypatch.setattr(choice, "LevelSamples", Unseen)
    monkeypatch.setattr(choice, "alignment_score", score)
    got = held_out_scores(prepared, coarse, None, {"max_points": 10}, 1.0, fit=fit)
    assert scored == [(est, train, fold)
                      for train, fold in (([1, 3], [0, 2, 4]), ([0, 2, 4], [1, 3]))
                      for est in ("rotation", "pose")]
    # fold 0 left out of both: the mean over every fold would have taken pose (0.45 > 0.40)
    assert got == {"rotation": 0.50, "pose": 0.45} and choose(got) == "rotation"
    # a fold of one pair holds nothing out worth scoring
    assert held_out_scores(prepared[:3], coarse[:3], None, {"max_points": 10}, 1.0,
                           fit=fit) is None


def test_choose_takes_pose_only_where_it_scores_higher_on_held_out_pairs():
    assert choose({"rotation": 0.60, "pose": 0.61}) == "pose"
    assert choose({"rotation": 0.61, "pose": 0.60}) == "rotation"
    assert choose({"rotation": float("nan"), "pose": 0.6}) == "rotation"
    assert choose({"rotation": 0.6, "pose": float("nan")}) == "rotation"
    assert choose(None) == "rotation"


def test_held_out_finds_the_translation_where_the_pairs_held_out_ask_for_it():
    """The analytic scene's depths make the EVK4's translation error visible: on held-out
    pairs pose explains them better, so `held_out` takes it and reaches 0.03 deg (0.013),
    where rotation-only stays at its floor (0.077)."""
    pairs, _ = _pairs("evk4", 6, seed=11)
    geo = _geometry("evk4")
    prior = invert_transform(RIG.T_rig_sensor("evk4"))
    truth = invert_transform(RIG.T_rig_sensor("evk4") @ PERTURB["evk4"])
    entry = calibrate_camera(pairs, geo, prior, {"estimate_by_camera": {"evk4": "held_out"}},
                             "evk4").entry
    # the two held-out scores are close (0.5406 / 0.5403): the figure that matters is the truth
    assert entry["estimate"] == "pose" and set(entry["estimate_held_out"]) == {"rotation", "pose"}
    est = np.asarray(entry["T_cam_ref"])
    assert entry["refined"] and rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T) <= 0.03


def test_a_correction_beyond_the_bound_is_refused_and_flagged(caplog):
    pairs, _ = _pairs("davis", 2, seed=3)
    prior = invert_transform(RIG.T_rig_sensor("davis"))
    with caplog.at_level(logging.WARNING, logger="mmid.calibrate"):
        fit = calibrate_camera(pairs, _geometry("davis"), prior,
                               {**CHEAP, "max_rotation_deg": 0.5}, "davis")
    entry = fit.entry
    assert not entry["refined"]
    assert fit.verdict.refusal is Refusal.ROTATION_BEYOND_BOUND
    assert entry["flag"] == fit.verdict.flag and "max_rotation_deg" in entry["flag"]
    np.testing.assert_array_equal(np.asarray(entry["T_cam_ref"]), prior)
    assert entry["after"] == entry["before"]
    assert any("max_rotation_deg" in r.getMessage() for r in caplog.records)


def test_unrelated_images_do_not_improve_the_score_and_keep_the_prior(caplog):
    pairs, _ = _pairs("davis", 2, seed=5)
    rng = np.random.default_rng(0)
    for p in pairs:  # the camera saw something else entirely
        p.observed = rng.uniform(0, 255, p.observed.shape).astype(np.float32)
    prior = invert_transform(RIG.T_rig_sensor("davis"))
    with caplog.at_level(logging.WARNING, logger="mmid.calibrate"):
        fit = calibrate_camera(pairs, _geometry("davis"), prior, CHEAP, "davis")
    entry = fit.entry
    assert not entry["refined"] and entry["flag"]
    assert fit.verdict.refusal is not None and entry["flag"] == fit.verdict.flag
    np.testing.assert_array_equal(np.asarray(entry["T_cam_ref"]), prior)
    assert caplog.records


def test_cli_registers_calibrate():
    from mmid.cli import build_parser

    args = build_parser().parse_args(["calibrate", "--ingest", "a", "--sync", "a.json",
                                      "--out", "c.json"])
    assert callable(args.func)


def test_config_schema_defaults_are_the_library_defaults():
    from mmid.calibrate import DEFAULTS
    from mmid.config import config_schema, validate

    assert validate({}, config_schema(), "config")["calibrate"] == DEFAULTS


def test_top_indices_is_the_stable_argsort_head():
    rng = np.random.default_rng(0)
    for n, k in ((100, 10), (1000, 999), (50, 50), (10, 20), (1000, 300)):
        for values in (rng.random(n).astype(np.float32),
                       rng.integers(0, 5, n).astype(np.float32)):  # many ties
            np.testing.assert_array_equal(top_indices(values, k),
                                          np.argsort(-values, kind="stable")[:k])


def test_ecc_levels_cap_the_finer_level_at_640_px():
    from mmid.calibrate.coarse import ecc_levels

    assert ecc_levels(320) == (0.5, 1.0)  # the demo's EVK4: half, then full resolution
    assert ecc_levels(346) == (0.5, 1.0)  # the DAVIS
    assert ecc_levels(640) == (0.5, 1.0)
    assert ecc_levels(641) == (0.25, 0.5)
    assert ecc_levels(1280) == (0.25, 0.5)  # the EVK4 at its native 1280x720


def test_each_level_stops_once_its_steps_are_below_the_tolerance():
    pairs, _ = _pairs("davis", 2, seed=5)
    prior = invert_transform(RIG.T_rig_sensor("davis"))
    opts = {"blur_px": [3.0, 1.5], "iterations": 15, "max_points": 3000,
            "estimate": "pose"}
    tight = calibrate_camera(pairs, _geometry("davis"), prior, {**opts, "step_tol_px": 1e-9},
                             "davis").entry
    loose = calibrate_camera(pairs, _geometry("davis"), prior, {**opts, "step_tol_px": 0.005},
                             "davis").entry
    n_tight = [lv["iterations"] for lv in tight["levels"]]
    n_loose = [lv["iterations"] for lv in loose["levels"]]
    assert all(a < b for a, b in zip(n_loose, n_tight, strict=True)), (n_loose, n_tight)
    a, b = np.asarray(tight["T_cam_ref"]), np.asarray(loose["T_cam_ref"])
    assert rotation_angle_deg(a[:3, :3] @ b[:3, :3].T) < 0.005
    assert np.linalg.norm(a[:3, 3] - b[:3, 3]) < 2e-4


def test_the_overlay_keeps_one_pixel_edges_when_shrunk(tmp_path):
    import cv2

    from mmid.calibrate.figures import overlay_panel
    from mmid.drawing import write_png

    obs = np.full((720, 1280), 100, np.uint8)
    edges = np.zeros((720, 1280), bool)
    edges[:, 641] = True
    panel = overlay_panel(obs, edges, 480)
    assert panel.shape == (270, 480, 3)
    red = np.all(panel == (230, 38, 38), axis=2)
    assert red.any(axis=1).all() and red.sum(axis=1).max() == 1
    assert (panel[~red] == 100).all()
    path = tmp_path / "o.png"
    write_png(path, panel)
    np.testing.assert_array_equal(cv2.imread(str(path))[..., ::-1], panel)


def test_a_long_flag_wraps_onto_more_rows():
    from mmid.drawing import text_bar, text_lines

    assert text_lines(480, "short").shape == (20, 480, 3)
    long = ("the observations do not match the prediction: edge alignment 0.1000 after "
            "refinement, below min_alignment 0.15")
    rows = text_lines(300, long)
    assert rows.shape[0] >= 3 * 20 and rows.shape[0] % 20 == 0 and rows.shape[1] == 300
    # every row carries text: none is blank
    assert all((rows[k:k + 20] < 255).any() for k in range(0, rows.shape[0], 20))
    assert text_bar(300, long).shape == (22, 300, 3)


def test_a_pair_whose_homography_has_no_rotation_is_set_aside_not_fatal(monkeypatch):
    # SIFT matches on a person walking through can give a homography of rank < 3: that pair
    # says nothing about the extrinsic, and the calibration goes on with the others
    import cv2

    from mmid.calibrate import coarse
    from mmid.calibrate.pairs import Prepared

    rng = np.random.default_rng(0)
    img = (rng.random((120, 160)) * 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 1.5)
    ones = np.ones(img.shape, dtype=bool)
    p = Prepared(depth=np.ones(img.shape, np.float32), pred=img.astype(np.float32),
                 pred_valid=ones, pred_grey=img, obs=img.astype(np.float32), obs_valid=ones,
                 obs_grey=img, kind="grey", where="rec r, pair 0", motion=np.eye(3),
                 omega_cam=None, dt_s=0.0, fine_pred=img.astype(np.float32),
                 fine_obs=img.astype(np.float32))
    k = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    flat = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 0.0]])  # maps every pixel to infinity
    monkeypatch.setattr(cv2, "findHomography",
                        lambda a, b, *args, **kw: (flat, np.ones((len(a), 1), np.uint8)))
    r, why = coarse._rotation_from_features(p, k)
    assert r is None and "degenerate homography" in why


@pytest.mark.parametrize("stream", ["d435i_depth", "d435i_color", "davis"])
def test_pairs_from_stamps_past_the_frames_are_refused_naming_the_file(tmp_path, stream):
    from helpers.scene import write_ingest

    from mmid.calibrate import DEFAULTS
    from mmid.calibrate.pairing import select_pairs
    from mmid.errors import CalibrationInputError
    from mmid.formats.ingest_layout import IngestLayout

    ing, sync_json, _ = write_ingest(tmp_path / "rec", n=3)
    stack = IngestLayout(ing).frames(stream)
    np.save(stack, np.load(stack)[:1])  # a half-replaced ingest: three stamps, one frame
    with pytest.raises(CalibrationInputError, match=f"{stream}.npy: {stream} holds 1 frames"):
        select_pairs(ing, sync_json, "davis", 3, DEFAULTS)


def test_pairs_fill_spans_without_a_usable_window_from_the_usable_ones_elsewhere():
    """A dim recording's usable EVK4 windows bunch in its few quick turns: one per span
    would give two pairs of eight; the fill takes the best others, a quarter span apart."""
    from mmid.calibrate.pairing import pick_per_span, pick_spread

    n = 320  # candidates (RGB frames); eight spans of 40
    ok = np.zeros(n, bool)
    ok[45:80] = ok[200:240] = True  # two turns, in spans 1 and 5
    cost = -np.abs(np.sin(np.arange(n) * 0.37))  # the turn rate, negated
    assert len(pick_per_span(cost, ok, 8)) == 2
    got = pick_spread(cost, ok, 8)
    gap = n // 32  # a quarter span
    assert len(got) == 6 and got == sorted(got) and all(ok[got])
    assert min(np.diff(got)) >= gap
    # the fill stops only when no usable window is left a quarter span from every one taken
    assert not any(ok[c] and min(abs(c - g) for g in got) >= gap for c in range(n))
    assert set(pick_per_span(cost, ok, 8)) <= set(got)
    # where every span has a usable window, the spans' choice stands alone
    assert pick_spread(cost, np.ones(n, bool), 8) == pick_per_span(cost, np.ones(n, bool), 8)
    # fewer usable windows than pairs asked: those a quarter span apart (101 is too near 100)
    few = np.zeros(n, bool)
    few[[3, 100, 101]] = True
    assert pick_spread(cost, few, 8) == [3, 100]
