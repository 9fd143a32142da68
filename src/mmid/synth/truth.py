"""The ground truth beside each synthetic bag: ``truth.npz`` (arrays) and ``truth.json``.

Tests and QA read it; the pipeline never does. Layout (all times int64 µs unless noted):

truth.json: ``id``, ``seed``, ``spec`` (resolved), ``bag_format``, ``evk4_driver``,
``topics`` (stream -> topic, type, frame_id), ``clocks`` (``d435i``/``davis``/``evk4``:
``offset_us``, ``drift`` with ``t_ref = offset_us + (1 + drift) * t_sensor``; ``host``:
``offset_us`` of the bag record time over the reference), ``T_cam_ref`` and ``T_rig_sensor``
(true, 4x4, ref = rig = ``d435i_color``), ``T_rig_sensor_nominal`` (rig.yaml), ``perturbation``
(per event camera: rotation in degrees, translation in metres, ``T_nominal_true``),
``intrinsics`` (per camera as rendered, after scaling: width, height, K, D), ``imu_bias``,
``counts`` (events per camera, frames, IMU samples, messages per stream), ``t0_us``, ``t1_us``,
``lights`` (flicker frequency, amplitude and phase, switch times, off level, ramp;
mmid.synth.lights), ``people`` (per person: height, peak speed, stride and the timeline of walks, stands and waves
with times in s since the start and floor positions (x, z) in the world frame).

truth.npz: ``depth_t_ref`` (N,) the D435i depth header stamps (= reference clock);
``depth_{davis,evk4}`` (N, H, W) float32 metres rendered directly in the event camera at each
depth time (0 = no surface); ``dynamic_{d435i_color,d435i_depth,davis,evk4}`` (N, H, W) bool, at
the same depth times: the pixel sees a moving person (all False in a static recording); a
person's surfaces are in ``depth_*`` like any other; ``traj_t_ref`` (M,) float64, ``traj_T_w_rig`` (M, 4, 4),
``traj_omega_rig`` (M, 3) rad/s body frame; ``{stream}_t`` header stamps (sensor clock) and
``{stream}_t_ref`` (float64 true times) for ``d435i_color``, ``d435i_depth``, ``davis``,
``d435i_imu``, ``davis_imu``; ``T_cam_ref_{cam}`` for every camera.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from mmid.formats.files import atomic_path, dumps_json
from mmid.rig import Rig
from mmid.synth.recording import CAMERAS, SynthRecording
from mmid.synth.spill import SpilledArray, blocks

TRAJ_RATE_HZ = 200.0


def truth_arrays(rec: SynthRecording) -> dict[str, np.ndarray | SpilledArray]:
    out: dict[str, np.ndarray | SpilledArray] = {}
    out["depth_t_ref"] = rec.frames["d435i_depth"].t.astype(np.int64)
    # make_arrays makes these float32 and bool already, spilled or not: passed on as they are.
    for cam, depth in rec.truth_depth.items():
        out[f"depth_{cam}"] = depth
    for cam, mask in rec.dynamic.items():
        out[f"dynamic_{cam}"] = mask
    n = int(np.floor((rec.t1_us - rec.t0_us) * 1e-6 * TRAJ_RATE_HZ)) + 1
    t = rec.t0_us + np.arange(n) * (1e6 / TRAJ_RATE_HZ)
    tau = (t - rec.t0_us) * 1e-6
    out["traj_t_ref"] = t
    out["traj_T_w_rig"] = rec.trajectory.pose(tau)
    out["traj_omega_rig"] = rec.trajectory.angular_velocity(tau)
    for stream, fs in rec.frames.items():
        out[f"{stream}_t"] = fs.t.astype(np.int64)
        out[f"{stream}_t_ref"] = fs.t_ref.astype(np.float64)
    for stream, im in rec.imu.items():
        out[f"{stream}_t"] = im.t.astype(np.int64)
        out[f"{stream}_t_ref"] = im.samples.t_ref_us.astype(np.float64)
    for cam in CAMERAS:
        out[f"T_cam_ref_{cam}"] = rec.T_cam_ref(cam)
    return out


def truth_document(rec: SynthRecording, rig: Rig, topics: dict, counts: dict) -> dict:
    spec = rec.spec
    clocks = {name: {"offset_us": c.offset_us, "drift": c.drift} for name, c in rec.clocks.items()}
    clocks["host"] = {"offset_us": int(spec["clocks"]["host_offset_us"]), "drift": 0.0}
    ev_counts = {cam: int(e.t.size) for cam, e in rec.events.items()}
    return {
        "id": spec["id"],
        "seed": spec["seed"],
        "spec": spec,
        "bag_format": spec["bag_format"],
        "evk4_driver": spec["evk4_driver"],
        "topics": {k: {"topic": v[0], "type": v[1], "frame_id": v[2]} for k, v in topics.items()},
        "clocks": clocks,
        "T_cam_ref": {cam: rec.T_cam_ref(cam) for cam in CAMERAS},
        "T_rig_sensor": {name: t for name, t in sorted(rec.T_rig_sensor.items())},
        "T_rig_sensor_nominal": {name: rig.T_rig_sensor(name) for name in sorted(rig.poses)},
        "perturbation": rec.perturbation,
        "intrinsics": {cam: rec.cameras[cam].to_dict() for cam in CAMERAS},
        "imu_bias": {k: {"gyro": v.samples.gyro_bias, "accel": v.samples.accel_bias}
                     for k, v in rec.imu.items()},
        "counts": {"events": ev_counts,
                   "frames": {k: int(v.t.size) for k, v in rec.frames.items()},
                   "imu": {k: int(v.t.size) for k, v in rec.imu.items()},
                   "messages": counts},
        "t0_us": rec.t0_us,
        "t1_us": rec.t1_us,
        "lights": rec.lights.to_dict() if rec.lights is not None else None,
        "people": [{"height_m": p.height, "peak_speed_mps": p.speed, "stride_m": p.stride,
                    "timeline": [{"t0_s": leg.t0, "t1_s": leg.t1,
                                  "action": "walk" if leg.walk else ("wave" if leg.wave
                                                                     else "stand"),
                                  "from_xz_m": list(leg.a), "to_xz_m": list(leg.b)}
                                 for leg in p.legs]}
                   for p in rec.people],
    }


# The truth's depth and masks are most of a synthetic recording's output beside its bag; at
# numpy's level (zlib's default, 6) deflating them was a tenth of native synthesis (1.6 of 15.5
# CPU-s of a 0.3-s recording). Level 1 takes a fraction of that for a slightly larger file.
TRUTH_DEFLATE_LEVEL = 1


def write_npz(path: str | Path, arrays: dict[str, np.ndarray | SpilledArray]) -> None:
    """A compressed .npz with fixed zip timestamps, so the same arrays give the same bytes
    (with one zlib; the system's, which the lock does not pin: truth.npz is not released).

    Each member is streamed block by block (a spilled array never comes into memory whole):
    the .npy header numpy writes, then the array's C-order bytes, deflated at
    TRUTH_DEFLATE_LEVEL. ``numpy.load`` reads it as any .npz."""
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            a = arrays[name]
            if not isinstance(a, SpilledArray):
                a = np.ascontiguousarray(a)
            head = io.BytesIO()
            np.lib.format.write_array_header_1_0(head, {
                "descr": np.lib.format.dtype_to_descr(a.dtype), "fortran_order": False,
                "shape": tuple(a.shape)})
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            # ZipFile.open takes a ZipInfo's own level (3.13 names it compress_level and keeps
            # this name as its alias)
            info._compresslevel = TRUTH_DEFLATE_LEVEL
            # The size known up front, as ZipFile.writestr sets it: the same zip64 choice and
            # so the same header bytes.
            info.file_size = len(head.getvalue()) + a.nbytes
            with zf.open(info, "w") as member:
                member.write(head.getvalue())
                for _, block in blocks(a):
                    member.write(block.tobytes())


def write_truth(rec: SynthRecording, rig: Rig, topics: dict, counts: dict, truth_npz: Path,
                truth_json: Path) -> None:
    write_npz(truth_npz, truth_arrays(rec))
    with atomic_path(truth_json) as tmp:
        tmp.write_text(dumps_json(truth_document(rec, rig, topics, counts)))
