"""Extrinsic-calibration accuracy on the demo rows of sequences.tsv (mmid.synth recordings).

Each synthetic row of the sheet is synthesised with the synth defaults (5 s, EVK4 320x180,
DAVIS 346x260), written in the ingest layout with its true sync.json, and calibrated with
the pipeline's entry point and defaults (rotation only; ``--pose`` also runs
``estimate: pose``). Per row and camera it prints, side by side with two references, the
prior's rotation error and the *rotation-only floor* (rotation and depth-edge error of the best
rotation-only correction, given the translation perturbation it cannot see: ~t/z), the
estimate's rotation error, its distance from that best rotation, its depth-edge reprojection
error against the truth, and the event lag found.

    .venv/bin/python benchmarks/bench_calibrate.py [--rows syn_office_bright ...]
        [--duration 5.0] [--pose] [--no-translation]

``--no-translation`` draws the same rotations with the translation perturbation set to 0.
Synthesis dominates the time (about 1-4 min per 5 s row on one core).
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from helpers.calibration_truth import (  # noqa: E402
    _edge_error_px,
    rotation_only_best,
    write_ingest,
)

from mmid.calibrate import run_calibrate  # noqa: E402
from mmid.config import load_sequences  # noqa: E402
from mmid.rig import load_rig, rotation_angle_deg  # noqa: E402
from mmid.synth import make_arrays  # noqa: E402

RIG = ROOT / "calibration" / "rig.yaml"


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", nargs="*", help="sheet ids (default: every synthetic row)")
    ap.add_argument("--duration", type=float, help="override duration_s")
    ap.add_argument("--pose", action="store_true", help="also run estimate: pose")
    ap.add_argument("--no-translation", action="store_true",
                    help="perturb the rotation only (perturbation.max_translation_m = 0)")
    ap.add_argument("--scale", nargs="*", default=[], metavar="SENSOR=S",
                    help="render scales over the synth defaults, e.g. evk4=1 (the EVK4's "
                         "native 1280x720) d435i_color=0.5")
    args = ap.parse_args()
    scale = {k: float(v) for k, v in (a.split("=", 1) for a in args.scale)}
    rows = load_sequences(ROOT / "sequences.tsv")
    ids = args.rows or [k for k, r in rows.items() if str(r["source"]).startswith("synth:")]
    estimates = ["rotation", "pose"] if args.pose else ["rotation"]
    print(f"load average at start: {load_average()}\n")
    print("| row | camera | estimate | perturbation deg / mm | prior err deg "
          "| rotation-only floor deg / px | rotation err deg | from the floor deg "
          "| edge err px | event lag px | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rig = load_rig(RIG)
    for rid in ids:
        spec = dict(rows[rid])
        if args.duration:
            spec["duration_s"] = args.duration
        if scale:
            spec["scale"] = {**spec.get("scale", {}), **scale}
        if args.no_translation:
            spec["perturbation"] = {"max_rotation_deg": 2.0, "max_translation_m": 0.0}
        rec = make_arrays(spec, rig)
        with tempfile.TemporaryDirectory() as tmp:
            ing, sync_json = write_ingest(rec, Path(tmp))
            for est in estimates:
                t0 = time.perf_counter()
                doc = run_calibrate([ing], [sync_json], RIG, Path(tmp) / est / "c.json",
                                    Path(tmp) / est, {"estimate": est}, ["davis", "evk4"])
                wall = time.perf_counter() - t0
                for cam in ("davis", "evk4"):
                    c = doc["cameras"][cam]
                    prior, got = np.asarray(c["T_cam_ref_prior"]), np.asarray(c["T_cam_ref"])
                    truth = rec.T_cam_ref(cam)
                    best = rotation_only_best(rec, cam, prior)
                    pert = rec.perturbation[cam]
                    lag = c.get("event_lag_px")
                    print(f"| {rid} | {cam} | {est} | {pert['rotation_deg']:.2f} / "
                          f"{pert['translation_m'] * 1000:.1f} | "
                          f"{rotation_angle_deg(prior[:3, :3] @ truth[:3, :3].T):.3f} | "
                          f"{rotation_angle_deg(best[:3, :3] @ truth[:3, :3].T):.3f} / "
                          f"{_edge_error_px(rec, cam, best):.2f} | "
                          f"{rotation_angle_deg(got[:3, :3] @ truth[:3, :3].T):.3f}"
                          f"{'' if c['refined'] else ' (refused)'} | "
                          f"{rotation_angle_deg(got[:3, :3] @ best[:3, :3].T):.3f} | "
                          f"{_edge_error_px(rec, cam, got):.2f} | "
                          f"{'-' if lag is None or cam == 'davis' else f'{lag:.2f}'} | "
                          f"{wall:.0f} |", flush=True)
    print(f"\nload average at end: {load_average()}")


if __name__ == "__main__":
    main()
