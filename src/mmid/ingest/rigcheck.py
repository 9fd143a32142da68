"""A recording's camera_info against ``calibration/rig.yaml`` (pure functions).

Each camera_info stream is compared with the rig's camera it shows (``d435i_color``,
``d435i_depth``, ``davis``; depth aligned to colour shows ``d435i_color``): the resolution
must be the rig's or a uniform scale of it (then the rig's intrinsics are scaled to it, as
``CameraModel.scaled`` does), the focal lengths agree within ``focal_rel`` (relative), the
principal point within ``principal_rel`` of the image size, the distortion model is
plumb_bob (or names the same first five coefficients) and its coefficients agree within
``distortion_abs``. The verdict and every compared figure go into the ingest report; a
mismatch warns or refuses by ``policies.camera_info_mismatch``.
"""

from __future__ import annotations

import numpy as np

from mmid.errors import ConfigError
from mmid.rig import CameraModel, Rig

RIG_CAMERA = {"d435i_color": "d435i_color", "d435i_depth": "d435i_depth",
              "d435i_aligned_depth": "d435i_color", "davis": "davis", "evk4": "evk4"}
PLUMB_BOB_LIKE = ("plumb_bob", "rational_polynomial", "")


def compare(info: dict, model: CameraModel, tol: dict) -> dict:
    """The camera_info JSON ``info`` against ``model`` (the rig's, at native resolution):
    ``{"ok", "resolution", "rig_resolution", "scale", "mismatches": [...], figures}``."""
    w, h = int(info["width"]), int(info["height"])
    out: dict = {"resolution": [w, h], "rig_resolution": [model.width, model.height],
                 "tolerance": dict(tol), "mismatches": []}
    try:
        m = model.scaled(w, h)
    except ConfigError:
        out["mismatches"].append(f"resolution {w}x{h} is not the rig's {model.width}x"
                                 f"{model.height} nor a uniform scale of it")
        out["ok"] = False
        return out
    out["scale"] = round(w / model.width, 6)
    k = np.asarray(info["K"], dtype=np.float64).reshape(3, 3)
    f_rel = [abs(k[i, i] - m.K[i, i]) / m.K[i, i] for i in (0, 1)]
    c_rel = [abs(k[0, 2] - m.K[0, 2]) / w, abs(k[1, 2] - m.K[1, 2]) / h]
    out["focal_px"] = [float(k[0, 0]), float(k[1, 1])]
    out["rig_focal_px"] = [float(m.K[0, 0]), float(m.K[1, 1])]
    out["principal_px"] = [float(k[0, 2]), float(k[1, 2])]
    out["rig_principal_px"] = [float(m.K[0, 2]), float(m.K[1, 2])]
    if max(f_rel) > tol["focal_rel"]:
        out["mismatches"].append(f"focal length {out['focal_px']} px differs from the rig's "
                                 f"{out['rig_focal_px']} by {max(f_rel):.2%} (tolerance "
                                 f"{tol['focal_rel']:.2%})")
    if max(c_rel) > tol["principal_rel"]:
        out["mismatches"].append(f"principal point {out['principal_px']} px differs from the "
                                 f"rig's {out['rig_principal_px']} by {max(c_rel):.2%} of the "
                                 f"image (tolerance {tol['principal_rel']:.2%})")
    model_name = str(info.get("distortion_model", ""))
    d = np.zeros(5)
    given = np.asarray(info.get("D") or [], dtype=np.float64)[:5]
    d[:len(given)] = given
    out["distortion_model"] = model_name
    out["D"] = d.tolist()
    out["rig_D"] = m.D.tolist()
    if model_name not in PLUMB_BOB_LIKE:
        out["mismatches"].append(f"distortion model {model_name!r} is not the rig's plumb_bob")
    else:
        dd = float(np.abs(d - m.D).max())
        if dd > tol["distortion_abs"]:
            out["mismatches"].append(f"distortion {out['D']} differs from the rig's {out['rig_D']} "
                                     f"by up to {dd:.4f} (tolerance {tol['distortion_abs']})")
    out["ok"] = not out["mismatches"]
    return out


def check_camera_infos(infos: dict[str, dict], rig: Rig, tol: dict) -> dict[str, dict]:
    """Per camera_info stream: the comparison with its rig camera (streams the rig has no
    camera for are left out)."""
    out = {}
    for stream, info in sorted(infos.items()):
        cam = RIG_CAMERA.get(stream)
        if cam is None or cam not in rig.cameras:
            continue
        out[stream] = {"rig_camera": cam, **compare(info, rig.cameras[cam], tol)}
    return out
