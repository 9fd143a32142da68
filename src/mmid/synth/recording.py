"""A whole synthetic recording of the rig: every stream plus its ground truth.

The arrays that grow with the duration (frames, events, truth depth and masks) are made one
frame or one render step at a time and appended to :mod:`mmid.synth.spill` columns: in memory
for a test's small recording, in files of a scratch directory for ``run_synth``, so memory stays
flat however long the recording is.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from mmid.progress import Progress
from mmid.rig import CameraModel, Rig, invert_transform, make_transform
from mmid.synth import events as ev
from mmid.synth.clocks import Clock, recording_clocks, recording_t0_us, session_generator
from mmid.synth.imu import ImuSamples, simulate_imu
from mmid.synth.lights import Lights, make_lights
from mmid.synth.people import Person, draw_people, dress, parts_at
from mmid.synth.scene import Scene, make_scene, render, shade_rgb
from mmid.synth.spec import resolve_spec
from mmid.synth.spill import SpilledArray, column
from mmid.synth.teleop import make_teleop
from mmid.synth.trajectory import Motion, check_path, make_trajectory, start_xz

log = logging.getLogger(__name__)

CAMERAS = ("d435i_color", "d435i_depth", "davis", "evk4")
EVENT_CAMERAS = ("davis", "evk4")
PERTURBED = ("davis", "evk4")


@dataclass
class EventStream:
    """Events as the sensor stamps them: ``t`` int64 µs in the camera's own clock."""

    t: np.ndarray | SpilledArray
    x: np.ndarray | SpilledArray
    y: np.ndarray | SpilledArray
    p: np.ndarray | SpilledArray
    width: int
    height: int


@dataclass
class FrameStream:
    """Frames with header stamps in the sensor's clock and true times in the reference clock."""

    t: np.ndarray  # int64 µs, sensor clock (= reference for the D435i)
    t_ref: np.ndarray  # float64 µs, reference clock
    images: np.ndarray | SpilledArray


@dataclass
class ImuStream:
    t: np.ndarray  # int64 µs, sensor clock
    samples: ImuSamples


@dataclass
class SynthRecording:
    """Everything ``make_arrays`` synthesises; ``run_synth`` writes it as a bag plus truth."""

    spec: dict
    clocks: dict[str, Clock]
    cameras: dict[str, CameraModel]  # as rendered (scaled)
    T_rig_sensor: dict[str, np.ndarray]  # true poses, rig = d435i_color
    perturbation: dict[str, dict]
    trajectory: Motion
    scene: Scene
    frames: dict[str, FrameStream] = field(default_factory=dict)
    imu: dict[str, ImuStream] = field(default_factory=dict)
    events: dict[str, EventStream] = field(default_factory=dict)
    # (N, H, W) float32 m
    truth_depth: dict[str, np.ndarray | SpilledArray] = field(default_factory=dict)
    # Per camera, (N, H, W) bool at the depth frames' times: the pixel sees a moving person.
    dynamic: dict[str, np.ndarray | SpilledArray] = field(default_factory=dict)
    people: tuple[Person, ...] = ()
    lights: Lights | None = None
    depth_scale_m: float = 0.001  # metres per depth count (rig.yaml's d435i_depth)

    @property
    def t0_us(self) -> int:
        return int(self.spec["t0_us"])

    @property
    def t1_us(self) -> int:
        return int(self.spec["t0_us"] + round(self.spec["duration_s"] * 1e6))

    def T_cam_ref(self, cam: str) -> np.ndarray:  # noqa: N802 - the transform's name
        return invert_transform(self.T_rig_sensor[cam])


def _random_rotation(rng: np.random.Generator, max_deg: float) -> tuple[np.ndarray, float]:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    ang = np.deg2rad(max_deg * rng.uniform(0.25, 1.0))
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    r = np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * (k @ k)
    return r, float(np.rad2deg(ang))


def true_extrinsics(rng: np.random.Generator, rig: Rig, pert_spec: dict
                    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
    """Rig poses with a small unknown perturbation of the event cameras (their IMU moves along)."""
    poses = {name: rig.T_rig_sensor(name) for name in rig.poses}
    info: dict[str, dict] = {}
    for cam in PERTURBED:
        r, ang = _random_rotation(rng, float(pert_spec["max_rotation_deg"]))
        d = rng.normal(size=3)
        t = d / np.linalg.norm(d) * float(pert_spec["max_translation_m"]) * rng.uniform(0.25, 1.0)
        pert = make_transform(r, t)
        nominal = poses[cam]
        poses[cam] = nominal @ pert
        info[cam] = {"rotation_deg": ang, "translation_m": float(np.linalg.norm(t)),
                     "T_nominal_true": pert}
    if "davis_imu" in poses:
        poses["davis_imu"] = poses["davis"] @ rig.T_a_b("davis", "davis_imu")
    return poses, info


def scaled_cameras(rig: Rig, scale: dict) -> dict[str, CameraModel]:
    out = {}
    for cam in CAMERAS:
        m = rig.cameras[cam]
        s = float(scale.get(cam, 1.0))
        out[cam] = m.scaled(max(2, round(m.width * s)), max(2, round(m.height * s)))
    return out


def rays_cast_millions(spec: dict, rig: Rig) -> float:
    """The rays a recording's synthesis casts, in millions: what its time grows with.

    Every event camera at the render rate, and at the D435i's frame rate its colour, its depth
    and each event camera's truth depth; the DAVIS's grey frames at theirs."""
    spec = resolve_spec(spec)
    cams = scaled_cameras(rig, spec["scale"])
    rates = spec["rates"]
    px = {c: m.width * m.height for c, m in cams.items()}
    events = sum(px[c] for c in EVENT_CAMERAS)
    per_s = (float(spec["render_rate_hz"]) * events
             + float(rates["d435i_frames_hz"]) * (px["d435i_color"] + px["d435i_depth"] + events)
             + float(rates["davis_frames_hz"]) * px["davis"])
    return float(spec["duration_s"]) * per_s / 1e6


def _rays(cam: CameraModel) -> np.ndarray:
    return np.ascontiguousarray(cam.rays().reshape(-1, 3))


def _tau(t_ref: np.ndarray | float, t0: float) -> np.ndarray:
    return (np.asarray(t_ref, dtype=np.float64) - t0) * 1e-6


def _to_uint8(x: np.ndarray, rng: np.random.Generator, noise: float) -> np.ndarray:
    """Radiance to 8-bit grey levels: gamma 2.2, read noise of ``noise`` levels, rounded.

    In float32, in place: a native colour frame is 6.2M values, and float64 here cost 40 % more
    for precision far below the grey level (BENCHMARKS.md, "Synthesis")."""
    v = x.astype(np.float32)
    np.clip(v, 0, 1, out=v)
    np.power(v, np.float32(1 / 2.2), out=v)
    v *= np.float32(255)
    v += rng.standard_normal(v.shape, dtype=np.float32) * np.float32(noise)
    np.rint(v, out=v)
    np.clip(v, 0, 255, out=v)
    return v.astype(np.uint8)


def _exposure_gain(illumination: float) -> float:
    """Auto exposure that cannot fully make up for dim light (gain capped)."""
    return min(0.9 / illumination, 3.0)


def _depth_mm(rng: np.random.Generator, z: np.ndarray, depth_spec: dict, min_m: float,
              max_m: float, scale_m: float) -> np.ndarray:
    """D435i-like raw depth: noise growing with z^2, out of range, edge dropouts, random holes."""
    noisy = z * (1 + rng.normal(0, 1, z.shape) * float(depth_spec["noise_rel"]) * z)
    bad = (z < min_m) | (z > max_m) | (z <= 0)
    # Stereo matching fails along depth discontinuities: drop a band around every jump.
    jump = float(depth_spec["edge_jump_m"])
    edge = np.zeros(z.shape, dtype=bool)
    edge[:, 1:] |= np.abs(np.diff(z, axis=1)) > jump
    edge[1:, :] |= np.abs(np.diff(z, axis=0)) > jump
    r = int(depth_spec["edge_dropout_px"])
    if r > 0 and edge.any():
        edge = ndimage.binary_dilation(edge, iterations=r)
        edge &= rng.random(z.shape) < 0.8
    # Random holes: blobs from thresholded smooth noise, hole_fraction of the image.
    frac = float(depth_spec["hole_fraction"])
    holes = np.zeros(z.shape, dtype=bool)
    if frac > 0:
        blob = ndimage.gaussian_filter(rng.standard_normal(z.shape), 2.0)
        holes = blob > np.quantile(blob, 1 - frac)
    mm = np.rint(noisy / scale_m)
    mm[bad | edge | holes] = 0
    return np.clip(mm, 0, 65535).astype(np.uint16)


def _sensor_grid(clock: Clock, t0_ref: float, t1_ref: float, rate_hz: float, phase: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Sample times regular in the sensor's own clock: (stamps int64 µs, true ref times)."""
    s0 = float(clock.to_sensor(t0_ref)) + phase
    s1 = float(clock.to_sensor(t1_ref))
    period = 1e6 / rate_hz
    n = int(np.floor((s1 - s0) / period)) + 1
    stamps = np.rint(s0 + period * np.arange(n)).astype(np.int64)
    return stamps, clock.to_ref(stamps)


def _append_events(cols: dict, clock: Clock, width: int, ts: list, idx: list, pol: list
                   ) -> None:
    """One render step's events (each part time-sorted; all within the step) in time order."""
    t_all = np.concatenate(ts)
    order = np.argsort(t_all, kind="stable")
    i_all = np.concatenate(idx)[order]
    cols["t"].append(clock.to_sensor_us(t_all[order]))
    cols["x"].append((i_all % width).astype(np.uint16))
    cols["y"].append((i_all // width).astype(np.uint16))
    cols["p"].append(np.concatenate(pol)[order].astype(np.uint8))


def simulate_events(rng: np.random.Generator, scene: Scene, traj: Motion, cam: CameraModel,
                    t_rig_cam: np.ndarray, clock: Clock, t0: float, t1: float, spec: dict,
                    light: dict, name: str, background_rng: np.random.Generator,
                    people: tuple[Person, ...] = (), lights: Lights | None = None,
                    spill: Path | None = None) -> EventStream:
    """Render the camera at the render rate and run the contrast-threshold model over it.

    Between two renders the scene's radiance is interpolated linearly; flickering or switched
    lights (``lights``) are followed at their own, finer steps between the renders. Background
    activity is drawn step by step from ``background_rng``, so each step's events are complete
    when it ends and go out in time order (to ``spill``)."""
    rays = _rays(cam)
    focal = float(cam.K[0, 0])
    evs = spec["events"]
    step = 1e6 / float(spec["render_rate_hz"])
    n_steps = int(np.ceil((t1 - t0) / step))
    times = t0 + step * np.arange(n_steps + 1)
    times[-1] = t1
    sigma = float(light["log_noise_sigma"])
    refractory = float(evs["refractory_us"])
    steady = lights is None or lights.steady

    def view(t: float) -> tuple[np.ndarray, np.ndarray | float]:
        tau = float(_tau(t, t0))
        _, grey, _ = render(scene, traj.sensor_pose(tau, t_rig_cam), rays, focal,
                            parts=parts_at(people, tau))
        return grey, (rng.normal(0, sigma, grey.shape) if sigma > 0 else 0.0)

    def log_i(grey: np.ndarray, noise: np.ndarray | float, t: float) -> np.ndarray:
        li = ev.log_intensity(grey if steady else grey * lights.level(float(_tau(t, t0))))
        return li + noise if sigma > 0 else li

    g_prev, n_prev = view(times[0])
    l_prev = log_i(g_prev, n_prev, times[0])
    threshold = evs["camera_thresholds"].get(name) or evs["contrast_threshold"]
    state = ev.init_state(rng, l_prev, float(threshold), float(evs["threshold_sigma"]))
    bg_rate = float(light["background_rate_hz"])
    cols = {f: column(spill, f"events_{name}_{f}", (), dt) for f, dt in
            (("t", np.int64), ("x", np.uint16), ("y", np.uint16), ("p", np.uint8))}
    prog = Progress(f"synth events {name}", total=n_steps, logger=log)
    for k in range(n_steps):
        g_next, n_next = view(times[k + 1])
        m = 1 if steady else lights.substeps(float(_tau(times[k], t0)),
                                             float(_tau(times[k + 1], t0)))
        t_a = times[k]
        ts, idx, pol = [], [], []
        for j in range(1, m + 1):
            if j == m:
                t_b, l_b = times[k + 1], log_i(g_next, n_next, times[k + 1])
            else:
                w = j / m
                t_b = times[k] + w * (times[k + 1] - times[k])
                l_b = log_i((1 - w) * g_prev + w * g_next, (1 - w) * n_prev + w * n_next, t_b)
            t, i, p = ev.step_events(l_prev, l_b, state.ref, state.t_last, state.c_on,
                                     state.c_off, t_a, t_b, refractory)
            ts.append(t)
            idx.append(i)
            pol.append(p)
            l_prev, t_a = l_b, t_b
        bt, bi, bp = ev.background_events(background_rng, rays.shape[0], bg_rate, times[k],
                                          times[k + 1])
        _append_events(cols, clock, cam.width, ts + [bt], idx + [bi], pol + [bp])
        g_prev, n_prev = g_next, n_next
        prog.update()
    prog.close()
    out = {f: c.finish() for f, c in cols.items()}
    return EventStream(out["t"], out["x"], out["y"], out["p"], cam.width, cam.height)


def make_arrays(spec: dict, rig: Rig, spill: Path | None = None) -> SynthRecording:
    """Synthesise a recording from ``spec`` (config["synth"] + the row's fields).

    Deterministic from ``spec["seed"]``: each part draws from its own child generator, so
    changing, say, the render rate leaves the clocks and the extrinsics as they were. Rows
    with the same ``rig_session`` share the true extrinsics and their clocks' drift (both drawn
    from the session name; ``recording_clocks``).
    The long arrays are ndarrays, or with ``spill`` (a scratch directory that must outlive the
    recording's use) :class:`~mmid.synth.spill.SpilledArray` files there; the same bytes.
    """
    spec = resolve_spec(spec)
    # Children are drawn by position, so adding one leaves the others as they were. The 13th
    # is the bag writer's (record-time jitter); people take the 14th, the lights the 15th,
    # the DAVIS's and the EVK4's background activity the 16th and 17th.
    seeds = np.random.SeedSequence(spec["seed"]).spawn(17)
    rngs = [np.random.default_rng(s) for s in seeds]
    light = spec["lighting_presets"][spec["lighting"]]
    clocks = recording_clocks(rngs[0], spec)
    spec = {**spec, "t0_us": recording_t0_us(rngs[0], spec)}
    pert_rng = rngs[1]
    if spec["rig_session"]:
        pert_rng = session_generator(spec["rig_session"], "rig_session")
    poses, pert = true_extrinsics(pert_rng, rig, spec["perturbation"])
    cams = scaled_cameras(rig, spec["scale"])
    scene = make_scene(rngs[3], spec["environment"], float(light["illumination"]),
                       float(spec["events"]["texture_contrast"]))
    where = f"synthetic recording {spec['id']!r}"
    if spec["trajectory"]["mode"] == "teleop":
        traj: Motion = make_teleop(rngs[2], scene, start_xz(spec["environment"]),
                                   float(spec["duration_s"]), spec["trajectory"], where)
    else:
        traj = make_trajectory(rngs[2], spec["environment"], float(spec["duration_s"]),
                               spec["trajectory"])
    check_path(traj, scene, float(spec["duration_s"]), where)
    n_static = scene.n_surfaces
    people: tuple[Person, ...] = ()
    if spec["activity"] == "people":
        people = _draw_people(rngs[13], spec, scene, traj, cams["d435i_color"], where)
        scene = dress(rngs[13], scene, people)
    lights = make_lights(rngs[14], spec["lights"])
    rec = SynthRecording(spec, clocks, cams, poses, pert, traj, scene, people=people,
                         lights=lights)
    exposure_s = float(light["exposure_ms"]) * 1e-3
    t0, t1 = float(rec.t0_us), float(rec.t1_us)
    rates = spec["rates"]
    ref = clocks["d435i"]

    # D435i: colour and depth share their (reference-clock) frame times; one random phase.
    stamps, t_ref = _sensor_grid(ref, t0, t1, float(rates["d435i_frames_hz"]),
                                 rngs[4].uniform(0, 1e6 / float(rates["d435i_frames_hz"])))
    gain = _exposure_gain(scene.illumination)
    noise = float(light["image_noise_sigma"])
    color, depth = cams["d435i_color"], cams["d435i_depth"]
    rays_c, rays_d = _rays(color), _rays(depth)
    ev_rays = {c: _rays(cams[c]) for c in EVENT_CAMERAS}
    rgb = column(spill, "d435i_color", (color.height, color.width, 3), np.uint8)
    dmm = column(spill, "d435i_depth", (depth.height, depth.width), np.uint16)
    truth = {c: column(spill, f"truth_depth_{c}", (cams[c].height, cams[c].width), np.float32)
             for c in EVENT_CAMERAS}
    dynamic = {c: column(spill, f"dynamic_{c}", (cams[c].height, cams[c].width), bool)
               for c in ("d435i_color", "d435i_depth", *EVENT_CAMERAS)}
    dx = rig.extras.get("d435i_depth", {})
    rec.depth_scale_m = float(dx.get("depth_scale_m", 0.001))
    prog = Progress("synth d435i frames", total=len(stamps), logger=log)
    for tr in t_ref:
        tau = _tau(tr, t0)
        parts = parts_at(people, float(tau))
        _, g, sid = render(scene, traj.sensor_pose(tau, poses["d435i_color"]), rays_c,
                           color.K[0, 0], parts=parts)
        if not lights.steady:
            g = g * lights.exposure_mean(float(tau), exposure_s)
        rgb.append(_to_uint8(gain * shade_rgb(scene, g, sid), rngs[5], noise * 0.5).reshape(
            color.height, color.width, 3))
        dynamic["d435i_color"].append((sid >= n_static).reshape(color.height, color.width))
        z, _, sid = render(scene, traj.sensor_pose(tau, poses["d435i_depth"]), rays_d,
                           depth.K[0, 0], shade=False, parts=parts)
        dynamic["d435i_depth"].append((sid >= n_static).reshape(depth.height, depth.width))
        dmm.append(_depth_mm(rngs[6], z.reshape(depth.height, depth.width), spec["depth"],
                             float(dx.get("min_range_m", 0.2)),
                             float(dx.get("max_range_m", 8.0)),
                             float(dx.get("depth_scale_m", 0.001))))
        for c in EVENT_CAMERAS:
            zc, _, sid = render(scene, traj.sensor_pose(tau, poses[c]), ev_rays[c],
                                cams[c].K[0, 0], shade=False, parts=parts)
            truth[c].append(zc.reshape(cams[c].height, cams[c].width))
            dynamic[c].append((sid >= n_static).reshape(cams[c].height, cams[c].width))
        prog.update()
    prog.close()
    rec.frames["d435i_color"] = FrameStream(stamps, t_ref, rgb.finish())
    rec.frames["d435i_depth"] = FrameStream(stamps.copy(), t_ref.copy(), dmm.finish())
    rec.truth_depth = {c: col.finish() for c, col in truth.items()}
    rec.dynamic = {c: col.finish() for c, col in dynamic.items()}

    # DAVIS APS frames, regular in the DAVIS clock.
    davis = cams["davis"]
    stamps, t_ref = _sensor_grid(clocks["davis"], t0, t1, float(rates["davis_frames_hz"]),
                                 rngs[4].uniform(0, 1e6 / float(rates["davis_frames_hz"])))
    aps = column(spill, "davis", (davis.height, davis.width), np.uint8)
    for tr in t_ref:
        tau = float(_tau(tr, t0))
        _, g, _ = render(scene, traj.sensor_pose(tau, poses["davis"]), ev_rays["davis"],
                         davis.K[0, 0], parts=parts_at(people, tau))
        if not lights.steady:
            g = g * lights.exposure_mean(tau, exposure_s)
        aps.append(_to_uint8(gain * g, rngs[7], noise).reshape(davis.height, davis.width))
    rec.frames["davis"] = FrameStream(stamps, t_ref, aps.finish())

    # IMUs: the D435i's in the reference clock, the DAVIS's regular in its own clock.
    stamps, t_ref = _sensor_grid(ref, t0, t1, float(rates["d435i_imu_hz"]), 0.0)
    rec.imu["d435i_imu"] = ImuStream(stamps, simulate_imu(
        rngs[8], traj, t_ref, t0, poses["d435i_imu"], float(rates["d435i_imu_hz"]), spec["imu"]))
    stamps, t_ref = _sensor_grid(clocks["davis"], t0, t1, float(rates["davis_imu_hz"]), 0.0)
    rec.imu["davis_imu"] = ImuStream(stamps, simulate_imu(
        rngs[9], traj, t_ref, t0, poses["davis_imu"], float(rates["davis_imu_hz"]), spec["imu"]))

    for k, c in enumerate(EVENT_CAMERAS):
        rec.events[c] = simulate_events(rngs[10 + k], scene, traj, cams[c], poses[c], clocks[c],
                                        t0, t1, spec, light, c, rngs[15 + k], people,
                                        lights, spill=spill)
    return rec


def _draw_people(rng: np.random.Generator, spec: dict, scene: Scene, traj: Motion,
                 color: CameraModel, where: str) -> tuple[Person, ...]:
    """The row's people, on paths clear of the room, its furniture and the robot's walk."""

    def rig_xz(tau: np.ndarray) -> np.ndarray:
        return traj.position(tau)[:, [0, 2]]

    def rig_forward(tau: np.ndarray) -> np.ndarray:
        f = traj.rotation(tau)[:, :, 2][:, [0, 2]]
        return f / np.linalg.norm(f, axis=1, keepdims=True)

    half_fov = float(np.arctan(0.5 * color.width / color.K[0, 0]))
    return draw_people(rng, int(spec["people"]["count"]), scene.room, scene.boxes, rig_xz,
                       rig_forward, half_fov, float(spec["duration_s"]), where)
