"""The calibrate stage for one rig session: the recordings' frame pairs, each event camera's
fit, calibration.json (``mmid.formats.calibration_result``) and the overlay figures."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from mmid.calibrate.acceptance import no_pairs
from mmid.calibrate.figures import overlay_figure
from mmid.calibrate.fit import calibrate_camera
from mmid.calibrate.inputs import camera_model, camera_size, depth_scale, frames_size
from mmid.calibrate.options import EVENT_CAMERAS, resolve_options
from mmid.calibrate.pairing import select_pairs
from mmid.calibrate.pairs import Geometry, Pair
from mmid.errors import ConfigError
from mmid.formats import calibration_result as cr
from mmid.formats.ingest_layout import IngestLayout
from mmid.progress import Progress
from mmid.rig import invert_transform, load_rig

log = logging.getLogger(__name__)


def run_calibrate(ingest_dirs: list[Path], sync_jsons: list[Path], rig_path: Path,
                  out_json: Path, figure_dir: Path, options: dict,
                  cameras: list[str]) -> dict:
    """Calibrate one rig session (recordings sharing a mounting) and write calibration.json
    and ``figure_dir/overlay_{cam}.png``. Returns the written document.
    """
    ingest_dirs = [Path(p) for p in ingest_dirs]
    sync_jsons = [Path(p) for p in sync_jsons]
    if len(ingest_dirs) != len(sync_jsons) or not ingest_dirs:
        raise ConfigError("calibrate needs one sync.json per ingest directory (got "
                          f"{len(ingest_dirs)} ingest dirs, {len(sync_jsons)} sync files)")
    opts = resolve_options(options)
    rig = load_rig(rig_path)
    # camera models and the depth scale come from the first recording: the session shares them
    first = IngestLayout(ingest_dirs[0])
    src = opts["intrinsics"]
    color_cam, color_src = camera_model(rig.cameras["d435i_color"], first, "d435i_color",
                                        frames_size(first, "d435i_color"), src)
    depth_cam, depth_src = camera_model(rig.cameras["d435i_depth"], first, "d435i_depth",
                                        frames_size(first, "d435i_depth"), src)
    T_ref_depth = rig.T_a_b("d435i_color", "d435i_depth")  # noqa: N806
    entries: dict[str, dict] = {
        cr.REFERENCE: cr.reference_entry(color_cam, color_src),
        cr.DEPTH: cr.depth_entry(depth_cam, invert_transform(T_ref_depth), depth_src,
                                 depth_scale(first)),
    }
    prog = Progress("calibrate cameras", total=len(cameras), logger=log)
    for cam in cameras:
        if cam not in EVENT_CAMERAS:
            raise ConfigError(f"calibrate: unknown camera {cam!r}")
        model, model_src = camera_model(rig.cameras[cam], first, cam, camera_size(first, cam),
                                        src)
        per_rec = -(-int(opts["pairs"]) // len(ingest_dirs))
        pairs: list[Pair] = []
        r_ref_imu = (rig.T_a_b("d435i_color", "d435i_imu")[:3, :3]
                     if "d435i_imu" in rig.poses else np.eye(3))
        for ing, sj in zip(ingest_dirs, sync_jsons, strict=True):
            pairs += select_pairs(ing, sj, cam, per_rec, opts, r_ref_imu)
        T_prior = rig.T_a_b(cam, "d435i_color")  # noqa: N806
        geo = Geometry(depth_cam, color_cam, model, T_ref_depth)
        log.info("%s: %d frame pairs from %d recording(s)", cam, len(pairs), len(ingest_dirs))
        if pairs:
            fit = calibrate_camera(pairs, geo, T_prior, opts, cam)
            entry, verdict, prepared = fit.entry, fit.verdict, fit.prepared
        else:
            verdict, prepared = no_pairs(cam), []
            entry = {"T_cam_ref_prior": T_prior.tolist(), "T_cam_ref": T_prior.tolist(),
                     "refined": False, "pairs": [], "flag": verdict.flag,
                     "before": None, "after": None}
            log.warning("%s: %s", cam, verdict.flag)
        figure = Path(figure_dir) / f"overlay_{cam}.png"
        overlay_figure(figure, cam, entry, verdict, geo, pairs, prepared)
        entry[cr.FIGURE] = figure.name
        entry[cr.INTRINSICS_SOURCE] = model_src
        entries[cam] = cr.camera_entry(model, entry)
        prog.update()
    prog.close()
    doc = cr.calibration_document(rig.name, [p.parent.name for p in ingest_dirs], opts, entries)
    cr.write_calibration(out_json, doc)
    return doc
