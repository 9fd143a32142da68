"""Reprojection of depth and RGB into the event cameras, against the analytic scene's truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.scene import boundary_mask, camera, pose, render, write_ingest

from mmid.errors import MmidError
from mmid.reproject import (
    DepthReprojector,
    RgbReprojector,
    reproject_depth,
    reproject_depth_numpy,
    reproject_rgb,
    run_reproject,
)
from mmid.reproject import kernels as _zbuffer
from mmid.rig import invert_transform, make_transform, rotation_from_rpy_deg

WORLD = make_transform(rotation_from_rpy_deg([3.0, 5.0, 2.0]), [0.1, 0.05, 0.2])


def _visible_from(src, depth_src, dst, depth_dst, t_dst_src):
    """Target pixels whose true 3D point the source camera sees (inside it, not occluded)."""
    p = dst.rays().reshape(-1, 3) * depth_dst.reshape(-1, 1)
    q = (invert_transform(t_dst_src) @ np.c_[p, np.ones(len(p))].T).T[:, :3]
    uv, _ = src.project(q)
    inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] <= src.width - 0.5)
              & (uv[:, 1] >= -0.5) & (uv[:, 1] <= src.height - 0.5))
    iu = np.clip(np.floor(uv[:, 0] + 0.5).astype(int), 0, src.width - 1)
    iv = np.clip(np.floor(uv[:, 1] + 0.5).astype(int), 0, src.height - 1)
    seen = inside & (np.abs(depth_src[iv, iu] - q[:, 2]) < 0.02 * q[:, 2])
    return seen.reshape(depth_dst.shape)


@pytest.mark.parametrize(("name", "width"), [("davis", None), ("evk4", 640)])
def test_depth_matches_truth_rendered_in_the_event_camera(name, width):
    src, dst = camera("d435i_depth", 320), camera(name, width)
    depth_src, _ = render(src, WORLD @ pose("d435i_depth"))
    truth, _ = render(dst, WORLD @ pose(name))
    t = invert_transform(pose(name)) @ pose("d435i_depth")
    out = reproject_depth(depth_src.astype(np.float32), src, dst, t)
    assert out.dtype == np.float32 and out.shape == (dst.height, dst.width)
    both = (out > 0) & (truth > 0)
    rel = np.abs(out[both] - truth[both]) / truth[both]
    assert np.median(rel) <= 0.01
    # truth-valid pixels away from occlusion boundaries (and inside what the source sees)
    away = ~boundary_mask(truth) & _visible_from(src, depth_src, dst, truth, t)
    assert away.mean() > 0.5
    assert (out[away] > 0).mean() >= 0.95
    # the box occludes the wall: the nearest surface must win, so large errors stay rare
    assert (rel > 0.05).mean() < 0.01


def test_disoccluded_pixels_stay_invalid():
    """Where the target sees background hidden from the source, nothing is filled in."""
    src, dst = camera("d435i_depth", 320), camera("evk4", 640)
    depth_src, _ = render(src, WORLD @ pose("d435i_depth"))
    truth, _ = render(dst, WORLD @ pose("evk4"))
    t = invert_transform(pose("evk4")) @ pose("d435i_depth")
    out = reproject_depth(depth_src, src, dst, t)
    hidden = ~_visible_from(src, depth_src, dst, truth, t) & ~boundary_mask(truth, radius=3)
    assert hidden.sum() > 200  # the 10 cm baseline leaves a shadow beside the box
    assert (out[hidden] > 0).mean() < 0.05


def test_zbuffer_does_not_depend_on_write_order():
    src, dst = camera("d435i_depth", 160), camera("evk4", 320)
    depth_src, _ = render(src, WORLD @ pose("d435i_depth"))
    rp = DepthReprojector(src, dst, invert_transform(pose("evk4")) @ pose("d435i_depth"))
    rays = rp._rays.reshape(2, 1, -1)
    flat = depth_src.reshape(1, -1).astype(np.float32)
    perm = np.random.default_rng(1).permutation(flat.shape[1])
    outs = []
    for order in (np.arange(flat.shape[1]), perm, perm[::-1]):
        o = np.empty((dst.height, dst.width), np.float32)
        _zbuffer.splat_depth(np.ascontiguousarray(flat[:, order]), 1.0,
                             np.ascontiguousarray(rays[:, :, order]), rp._rot, rp._trans, dst.K,
                             dst.D, rp._r2max, rp._half_x, rp._half_y, o)
        outs.append(o)
    np.testing.assert_array_equal(outs[0], outs[1])
    np.testing.assert_array_equal(outs[0], outs[2])


def _splat_reference(depth, rays, rot, trans, k, d, half_x, half_y, shape):
    """splat_depth's footprints, one source pixel at a time in plain Python."""
    out = np.full(shape, np.inf)
    k1, k2, p1, p2, k3 = d
    for (i, j), z in np.ndenumerate(depth.astype(np.float64)):
        if not z > 0:
            continue
        x, y, zc = rot @ np.r_[rays[:, i, j].astype(np.float64), 1.0] * z + trans
        xn, yn = x / zc, y / zc
        r2 = xn * xn + yn * yn
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
        yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
        u, v = k[0, 0] * xd + k[0, 1] * yd + k[0, 2], k[1, 1] * yd + k[1, 2]
        hx, hy = half_x * z / zc, half_y * z / zc
        us = range(int(np.ceil(u - hx)), int(np.floor(u + hx)) + 1) or [int(np.floor(u + .5))]
        vs = range(int(np.ceil(v - hy)), int(np.floor(v + hy)) + 1) or [int(np.floor(v + .5))]
        for vv in vs:
            for uu in us:
                if 0 <= uu < shape[1] and 0 <= vv < shape[0]:
                    out[vv, uu] = min(out[vv, uu], np.float32(zc))
    out[np.isinf(out)] = 0
    return out.astype(np.float32)


@pytest.mark.parametrize("target_width", [48, 112])  # footprints up to 2x2 px; 3x3 and more
def test_splat_footprints_match_a_plain_reference_up_to_the_image_border(target_width):
    src, dst = camera("d435i_depth", 48), camera("evk4", target_width)
    depth_src, _ = render(src, WORLD @ pose("d435i_depth"))
    t = invert_transform(pose("evk4")) @ pose("d435i_depth")
    rp = DepthReprojector(src, dst, t)
    assert (0.5 < rp._half_x < 1) == (target_width == 48)
    got = rp(depth_src.astype(np.float32))
    want = _splat_reference(depth_src.astype(np.float32), rp._rays, rp._rot, rp._trans, dst.K,
                            dst.D, rp._half_x, rp._half_y, got.shape)
    edge = np.zeros(got.shape, bool)
    edge[[0, -1], :] = edge[:, [0, -1]] = True
    assert (got[edge] > 0).mean() > 0.5  # the border is written, so it is tested
    np.testing.assert_array_equal(got, want)


def test_numba_kernel_agrees_with_numpy_reference_without_splatting():
    src, dst = camera("d435i_depth", 640), camera("davis")  # 0.8 target px per source px
    depth_src, _ = render(src, WORLD @ pose("d435i_depth"))
    t = invert_transform(pose("davis")) @ pose("d435i_depth")
    a = reproject_depth(depth_src, src, dst, t, splat_margin=0.0)
    b = reproject_depth_numpy(depth_src, src, dst, t)
    assert (a > 0).mean() > 0.8
    assert np.mean(np.isclose(a, b, rtol=1e-5, atol=0)) > 0.999


def test_rgb_is_pixel_aligned_and_hidden_points_stay_black():
    dcam, ccam, dst = camera("d435i_depth", 320), camera("d435i_color", 480), camera("evk4", 640)
    depth_src, _ = render(dcam, WORLD @ pose("d435i_depth"))
    _, rgb = render(ccam, WORLD @ pose("d435i_color"))
    rgb8 = (rgb * 255 + 0.5).astype(np.uint8)
    truth_d, truth_rgb = render(dst, WORLD @ pose("evk4"))
    truth8 = (truth_rgb * 255 + 0.5).astype(np.uint8)
    t_ref_depth = pose("d435i_depth")
    dd = reproject_depth(depth_src, dcam, dst, invert_transform(pose("evk4")) @ t_ref_depth)
    occ_cam = ccam.scaled(320, 180)
    occ = reproject_depth(depth_src, dcam, occ_cam, t_ref_depth)
    out = reproject_rgb(rgb8, ccam, dd, dst, pose("evk4"), depth_src=occ)
    assert out.dtype == np.uint8 and out.shape == (dst.height, dst.width, 3)
    valid = out.any(axis=2)
    assert not valid[dd == 0].any()
    away = valid & ~boundary_mask(truth_d)
    err = np.abs(out.astype(int) - truth8)[away]
    assert err.mean() < 3.0
    # points the colour camera cannot see (beside the box) are left black, not painted with
    # the box: count painted pixels of the wrong colour over all pixels that have depth
    region = (dd > 0) & ~boundary_mask(truth_d, radius=1)
    plain = reproject_rgb(rgb8, ccam, dd, dst, pose("evk4"))

    def wrong(img):
        bad = img.any(axis=2) & (np.abs(img.astype(int) - truth8).max(axis=2) > 40)
        return bad[region].mean()

    assert wrong(out) < 0.005  # what is left lies on texture seams (room corners)
    assert wrong(out) < 0.5 * wrong(plain)


def _rgb_map_reference(depth_dst, rays, rot, trans, src, r2max, occ, occ_rel, occ_abs):
    """rgb_source_map in plain numpy: the colour pixel each target pixel samples, or -2."""
    z = depth_dst.astype(np.float64)
    p = np.stack([rays[0] * z, rays[1] * z, z], -1) @ rot.T + trans
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = (p[..., 0] ** 2 + p[..., 1] ** 2) / p[..., 2] ** 2
        uv, _ = src.project(p.reshape(-1, 3))  # the camera model's own distortion
    u, v = uv[:, 0].reshape(z.shape), uv[:, 1].reshape(z.shape)
    ok = ((z > 0) & (p[..., 2] > 1e-6) & (r2 <= r2max) & (u >= 0) & (v >= 0)
          & (u <= src.width - 1) & (v <= src.height - 1))
    uo = np.floor(np.where(ok, u + 0.5, 0) * occ.shape[1] / src.width).astype(int)
    vo = np.floor(np.where(ok, v + 0.5, 0) * occ.shape[0] / src.height).astype(int)
    inside = ok & (uo >= 0) & (vo >= 0) & (uo < occ.shape[1]) & (vo < occ.shape[0])
    zo = np.zeros_like(z)
    zo[inside] = occ[vo[inside], uo[inside]]
    ok &= ~(inside & (zo > 0) & (p[..., 2] > zo * (1 + occ_rel) + occ_abs))
    return np.where(ok, u, -2.0), np.where(ok, v, -2.0)


def test_rgb_source_map_matches_a_plain_reference():
    dcam, ccam, dst = camera("d435i_depth", 320), camera("d435i_color", 480), camera("evk4", 640)
    depth_src, _ = render(dcam, WORLD @ pose("d435i_depth"))
    dd = reproject_depth(depth_src, dcam, dst, invert_transform(pose("evk4")) @ pose("d435i_depth"))
    occ = reproject_depth(depth_src, dcam, ccam.scaled(320, 180), pose("d435i_depth"))
    rp = RgbReprojector(ccam, dst, pose("evk4"))
    map_u, map_v = (np.empty(dd.shape, np.float32) for _ in range(2))
    _zbuffer.rgb_source_map(dd, rp._rays, rp._rot, rp._trans, ccam.K, ccam.D, rp._r2max,
                            float(ccam.width), float(ccam.height), occ, 320 / ccam.width,
                            180 / ccam.height, 0.03, 0.02, map_u, map_v)
    want_u, want_v = _rgb_map_reference(dd, rp._rays, rp._rot, rp._trans, ccam, rp._r2max, occ,
                                        0.03, 0.02)
    valid = want_u >= 0
    assert 0.3 < valid.mean() < (dd > 0).mean()  # some pixels are hidden, most are not
    # the same pixels, but for points on a bound to within rounding (none on this scene)
    assert np.count_nonzero((map_u >= 0) != valid) <= 1e-4 * valid.size
    both = valid & (map_u >= 0)
    # one float32 step of difference: vectorised and scalar code contract multiply-adds apart
    np.testing.assert_allclose(map_u[both], want_u[both], rtol=0, atol=2e-4)
    np.testing.assert_allclose(map_v[both], want_v[both], rtol=0, atol=2e-4)
    assert ((map_u == -2) == (map_v == -2)).all() and (map_u[map_u < 0] == -2).all()


def test_rgb_refuses_what_remap_would_not_sample_into_its_buffer():
    ccam, dst = camera("d435i_color", 48), camera("evk4", 32)
    rp = RgbReprojector(ccam, dst, np.eye(4))
    depth = np.ones((dst.height, dst.width), np.float32)
    good = np.zeros((ccam.height, ccam.width, 3), np.uint8)
    for bad in (good.astype(np.uint16), np.zeros((ccam.height, ccam.width, 4), np.uint8)):
        with pytest.raises(MmidError, match="needs uint8"):
            rp(bad, depth)
    with pytest.raises(ValueError, match="out is"):
        rp(good, depth, out=np.zeros((dst.height, dst.width, 3), np.float32))
    assert rp(good, depth).shape == (dst.height, dst.width, 3)


def _write_calibration(calib: Path) -> None:
    from helpers.scene import RIG, SIZES

    from mmid.formats.files import write_json

    cams = {}
    for name in ("d435i_color", "d435i_depth", "davis", "evk4"):
        m = camera(name, SIZES[name])
        cams[name] = {**m.to_dict(), "T_cam_ref": invert_transform(RIG.T_rig_sensor(name))}
    write_json(calib, {"cameras": cams})


def test_run_reproject_writes_the_aligned_layout(tmp_path):
    from helpers.scene import SIZES

    ing, sync_json, poses = write_ingest(tmp_path / "rec", n=2)
    calib = tmp_path / "calibration.json"
    _write_calibration(calib)
    out, fig = tmp_path / "aligned", tmp_path / "qa" / "valid_density.png"
    summary = run_reproject(ing, sync_json, calib, out, fig, {}, ["davis", "evk4"])
    assert summary["frames"] == 2 and fig.stat().st_size > 1000
    for name in ("davis", "evk4"):
        m = camera(name, SIZES[name])
        depth = np.load(out / name / "depth.npy")
        rgb = np.load(out / name / "rgb.npy")
        assert depth.shape == (2, m.height, m.width) and depth.dtype == np.float32
        assert rgb.shape == (2, m.height, m.width, 3) and rgb.dtype == np.uint8
        s = pq.read_table(out / name / "samples.parquet").to_pydict()
        assert list(s) == ["sample", "t_ref", "t_cam", "depth_frame", "rgb_frame",
                           "valid_fraction"]
        assert s["sample"] == [0, 1] and s["rgb_frame"] == [0, 1]
        offset = {"davis": -123_456, "evk4": 250_000}[name]
        assert [a - b for a, b in zip(s["t_ref"], s["t_cam"], strict=True)] == [offset] * 2
        np.testing.assert_allclose(s["valid_fraction"], (depth > 0).mean(axis=(1, 2)))
        truth, _ = render(m, poses[1] @ pose(name))
        both = (depth[1] > 0) & (truth > 0)
        assert np.median(np.abs(depth[1][both] - truth[both]) / truth[both]) <= 0.01
    before = {p.name: p.read_bytes() for p in (out / "evk4").iterdir()}
    run_reproject(ing, sync_json, calib, out, fig, {}, ["davis", "evk4"])
    assert before == {p.name: p.read_bytes() for p in (out / "evk4").iterdir()}
    assert not list(tmp_path.glob(".aligned.tmp*"))


@pytest.mark.parametrize("stream", ["d435i_depth", "d435i_color"])
def test_stamps_past_the_frames_are_refused_naming_the_file(tmp_path, stream):
    from mmid.errors import ReprojectInputError
    from mmid.formats.ingest_layout import IngestLayout

    ing, sync_json, _ = write_ingest(tmp_path / "rec", n=2)
    calib = tmp_path / "calibration.json"
    _write_calibration(calib)
    stack = IngestLayout(ing).frames(stream)
    np.save(stack, np.load(stack)[:1])  # a half-replaced ingest: two stamps, one frame
    out = tmp_path / "aligned"
    with pytest.raises(ReprojectInputError, match=f"{stream}.npy: {stream} holds 1 frames, "
                       "the ingest's stamps name frame 1"):
        run_reproject(ing, sync_json, calib, out, tmp_path / "f.png", {}, ["davis", "evk4"])
    assert not out.exists() and not list(tmp_path.glob(".aligned.tmp*"))


def test_cli_registers_reproject():
    from mmid.cli import build_parser

    args = build_parser().parse_args(["reproject", "i", "s.json", "c.json", "o"])
    assert callable(args.func)


def test_config_schema_defaults_are_the_library_defaults():
    from mmid.config import config_schema, validate
    from mmid.reproject import DEFAULTS

    assert validate({}, config_schema(), "config")["reproject"] == DEFAULTS


def test_unknown_option_is_refused(tmp_path):
    from mmid.errors import ConfigError

    with pytest.raises(ConfigError, match="splat_margn"):
        run_reproject(tmp_path, tmp_path / "s.json", tmp_path / "c.json", tmp_path / "o",
                      tmp_path / "f.png", {"splat_margn": 0.2}, ["davis"])
