"""A textured room with a box, rendered exactly into any camera: the reprojection and calibration tests' ground truth."""

from __future__ import annotations

import numpy as np

from mmid.rig import CameraModel, invert_transform, load_rig, make_transform

RIG = load_rig("calibration/rig.yaml")


# Room: x in [-2, 2], y in [-1.2, 1.2] (y down), z in [-1, 4]; camera near the origin facing +z.
ROOM_LO = np.array([-2.0, -1.2, -1.0])


ROOM_HI = np.array([2.0, 1.2, 4.0])


BOX_LO = np.array([-0.5, -0.3, 1.4])


BOX_HI = np.array([0.3, 0.6, 1.9])


def _noise_tables(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.random((4, 3, 160, 160))  # per texture family, per channel


TEXTURE = _noise_tables(7)


CELL_M = 0.05


def _lookup(table: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a periodic noise table at metric coordinates (a, b)."""
    n = table.shape[-1]
    fa, fb = a / CELL_M, b / CELL_M
    ia, ib = np.floor(fa).astype(np.int64), np.floor(fb).astype(np.int64)
    wa, wb = fa - ia, fb - ib
    ia0, ib0, ia1, ib1 = ia % n, ib % n, (ia + 1) % n, (ib + 1) % n
    return (table[..., ib0, ia0] * (1 - wa) * (1 - wb) + table[..., ib0, ia1] * wa * (1 - wb)
            + table[..., ib1, ia0] * (1 - wa) * wb + table[..., ib1, ia1] * wa * wb)


def _slab_hits(o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance along rays ``o + s d`` to the room's inside and the box's outside, and a label."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        # inside of the room: the nearest exit
        t_room = np.minimum.reduce([np.where(inv[:, k] > 0, (ROOM_HI[k] - o[k]) * inv[:, k],
                                             (ROOM_LO[k] - o[k]) * inv[:, k]) for k in range(3)])
        room_axis = np.argmin(np.stack([np.where(inv[:, k] > 0, (ROOM_HI[k] - o[k]) * inv[:, k],
                                                 (ROOM_LO[k] - o[k]) * inv[:, k])
                                        for k in range(3)]), axis=0)
        t1 = (BOX_LO - o) * inv
        t2 = (BOX_HI - o) * inv
        tmin = np.minimum(t1, t2)
        tmax = np.maximum(t1, t2)
        t_enter = np.max(tmin, axis=1)
        box_axis = np.argmax(tmin, axis=1)
        t_exit = np.min(tmax, axis=1)
    box = (t_enter <= t_exit) & (t_enter > 0) & (t_enter < t_room)
    t = np.where(box, t_enter, t_room)
    label = np.where(box, 3 + box_axis, room_axis)
    return t, label


def render(cam: CameraModel, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: N803
    """Depth (z along the optical axis, metres) and linear RGB in [0, 1] seen by ``cam``."""
    rays = cam.rays().reshape(-1, 3)
    r, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d = rays @ r.T
    s, label = _slab_hits(o, d)
    p = o + s[:, None] * d
    family = label % 3
    coords = [(p[:, 1], p[:, 2]), (p[:, 0], p[:, 2]), (p[:, 0], p[:, 1])]
    rgb = np.zeros((p.shape[0], 3))
    for f in range(3):
        m = family == f
        a, b = coords[f]
        # box faces read the table 10 m away, so they do not continue the wall behind
        val = _lookup(TEXTURE[f], a[m] + 10 * (label[m] >= 3), b[m])
        rgb[m] = val.T
    depth = s * 1.0  # rays are unit-z in the camera, so s is the z depth
    return depth.reshape(cam.height, cam.width), (0.1 + 0.85 * rgb).reshape(
        cam.height, cam.width, 3)


def camera(name: str, width: int | None = None) -> CameraModel:
    cam = RIG.cameras[name]
    if width is None:
        return cam
    return cam.scaled(width, round(cam.height * width / cam.width))


def pose(name: str, T_world_rig: np.ndarray | None = None) -> np.ndarray:  # noqa: N803
    """T_world_sensor for the rig at ``T_world_rig`` (default: at the origin)."""
    base = np.eye(4) if T_world_rig is None else T_world_rig
    return base @ RIG.T_rig_sensor(name)


def boundary_mask(depth: np.ndarray, rel: float = 0.05, radius: int = 2) -> np.ndarray:
    """Pixels within ``radius`` of a depth discontinuity (relative jump above ``rel``)."""
    import cv2

    d = depth.astype(np.float64)
    jump = np.zeros(d.shape, bool)
    dx = np.abs(np.diff(d, axis=1)) > rel * np.minimum(d[:, 1:], d[:, :-1])
    dy = np.abs(np.diff(d, axis=0)) > rel * np.minimum(d[1:], d[:-1])
    jump[:, 1:] |= dx
    jump[:, :-1] |= dx
    jump[1:] |= dy
    jump[:-1] |= dy
    k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    return cv2.dilate(jump.astype(np.uint8), k) > 0


SIZES = {"d435i_color": 480, "d435i_depth": 320, "davis": 346, "evk4": 320}


OFFSETS_US = {"davis": -123_456, "evk4": 250_000}


def truth_pose(name: str, perturb: dict[str, np.ndarray] | None) -> np.ndarray:
    """T_rig_sensor of the scene's true rig: the nominal one with an optional perturbation."""
    t = RIG.T_rig_sensor(name)
    if perturb and name in perturb:
        t = t @ perturb[name]
    return t


def write_ingest(root, n: int = 3, perturb: dict[str, np.ndarray] | None = None,
                 seed: int = 0) -> tuple:
    """Write ``root/ingest`` and ``root/sync.json`` for ``n`` depth frames at 30 Hz.

    The rig moves between frames; the DAVIS APS frame is taken at each depth time, and EVK4
    events come from the log-intensity change across a 10 ms window around it. Returns
    (ingest_dir, sync_json, rig poses T_world_rig per frame).
    """
    import json
    from pathlib import Path

    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(root)
    ing = root / "ingest"
    for sub in ("frames", "events", "camera_info"):
        (ing / sub).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    from mmid.rig import rotation_from_rpy_deg

    t_ref = 1_000_000 + np.arange(n, dtype=np.int64) * 33_333
    poses = [make_transform(rotation_from_rpy_deg(rng.uniform(-8, 8, 3)),
                            rng.uniform(-0.25, 0.25, 3)) for _ in range(n)]
    cams = {k: camera(k, w) for k, w in SIZES.items()}
    depth, rgb, aps, ev = [], [], [], []
    for k in range(n):
        tw = poses[k]
        d, _ = render(cams["d435i_depth"], tw @ truth_pose("d435i_depth", perturb))
        depth.append(np.rint(d * 1000).astype(np.uint16))
        _, c = render(cams["d435i_color"], tw @ truth_pose("d435i_color", perturb))
        rgb.append((c * 255 + 0.5).astype(np.uint8))
        _, g = render(cams["davis"], tw @ truth_pose("davis", perturb))
        aps.append((g.mean(axis=2) * 255 + 0.5).astype(np.uint8))
        dt = make_transform(rotation_from_rpy_deg([0.0, 0.12, 0.04]), [0.002, 0.0, 0.0])
        te = truth_pose("evk4", perturb)
        _, g0 = render(cams["evk4"], tw @ invert_transform(dt) @ te)
        _, g1 = render(cams["evk4"], tw @ dt @ te)
        cnt = np.floor(np.abs(np.log(g1.mean(2)) - np.log(g0.mean(2))) / 0.1).astype(np.int64)
        y, x = np.nonzero(cnt)
        reps = cnt[y, x]
        xs, ys = np.repeat(x, reps), np.repeat(y, reps)
        t_evk4 = t_ref[k] - OFFSETS_US["evk4"]
        ts = t_evk4 - 5000 + rng.integers(0, 10_000, xs.size)
        ev.append((ts, xs, ys))
    for name, arr, t in (("d435i_depth", depth, t_ref), ("d435i_color", rgb, t_ref),
                         ("davis", aps, t_ref - OFFSETS_US["davis"])):
        np.save(ing / "frames" / f"{name}.npy", np.stack(arr))
        pq.write_table(pa.table({"index": np.arange(n, dtype=np.int64), "t": t,
                                 "t_record": t + 5000}), ing / "frames" / f"{name}.parquet")
    ts = np.concatenate([e[0] for e in ev])
    order = np.argsort(ts, kind="stable")
    pq.write_table(pa.table({"t": ts[order].astype(np.int64),
                             "x": np.concatenate([e[1] for e in ev])[order].astype(np.uint16),
                             "y": np.concatenate([e[2] for e in ev])[order].astype(np.uint16),
                             "p": np.ones(ts.size, np.uint8)}),
                   ing / "events" / "evk4.parquet", row_group_size=20_000)
    w, h = cams["evk4"].width, cams["evk4"].height
    (ing / "events" / "evk4.json").write_text(json.dumps(
        {"width": w, "height": h, "count": int(ts.size), "t0_us": int(ts.min()),
         "t1_us": int(ts.max())}))
    (ing / "camera_info" / "d435i_depth.json").write_text(json.dumps(
        {**cams["d435i_depth"].to_dict(), "frame_id": "depth", "depth_scale_m": 0.001}))
    sync_json = root / "sync.json"
    sync_json.write_text(json.dumps({"reference": "d435i", "clocks": {
        "d435i": {"offset_us": 0, "drift": 0.0, "method": "reference"},
        **{c: {"offset_us": o, "drift": 0.0, "method": "test"} for c, o in OFFSETS_US.items()}}}))
    return ing, sync_json, poses

