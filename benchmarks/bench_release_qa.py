"""The release QA's residual misalignment against the truth, on the synthetic rows of a build.

    .venv/bin/python benchmarks/bench_release_qa.py ROOT [--shift-px 4]

ROOT is a project tree after ``snakemake data`` (its work/{rec}/export, work/calib/{session}
and data/synthetic/{rec}/truth.json). Per row and camera: the true depth-edge displacement of
the released samples (their reprojected depth edges moved from the estimated extrinsic to the
true one: mean vector and mean length, px), the residual that ``mmid.release.alignment``
measures, and the same with the samples' depth moved by --shift-px along +/-x and +/-y (a
misalignment added on top), each marked FLAG where it passes the default QA bound.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from mmid.calibrate.images import depth_edges
from mmid.dataset import read_sample
from mmid.formats import release_layout as layout
from mmid.release import alignment as al
from mmid.release.options import release_options


def _picked(files: list[Path]) -> list[Path]:
    idx = np.unique(np.linspace(0, len(files) - 1, min(al.MAX_SAMPLES, len(files))).round()
                    .astype(int))
    return [files[i] for i in idx]


def true_displacement(files: list[Path], calib: dict, truth: dict, cam: str
                      ) -> tuple[np.ndarray, float]:
    """Where the true extrinsic puts the released depth edges, relative to where they are."""
    k = np.array(calib[cam]["K"])
    move = np.array(truth["T_cam_ref"][cam]) @ np.linalg.inv(np.array(calib[cam]["T_cam_ref"]))
    disp = []
    for f in _picked(files):
        d = read_sample(f, ["depth"])["depth"].astype(np.float64)
        v, u = np.nonzero(depth_edges(d))
        p = np.linalg.inv(k) @ np.stack([u, v, np.ones(u.size)]) * d[v, u]
        q = k @ (move[:3, :3] @ p + move[:3, 3:4])
        disp.append((q[:2] / q[2] - np.stack([u, v])).T)
    d = np.concatenate(disp)
    return d.mean(axis=0), float(np.linalg.norm(d, axis=1).mean())


def residual(files: list[Path], shift: tuple[int, int]) -> float | None:
    """``measure_alignment``'s residual with every sample's depth moved by ``shift`` px."""
    grids, counts = [], []
    for f in _picked(files):
        z = read_sample(f, ["depth", "sae"])
        depth = np.roll(z["depth"], shift=(shift[1], shift[0]), axis=(0, 1))
        grid, n = al.distance_grid(depth, z["sae"] >= al.RECENT)
        grids.append(grid)
        counts.append(n)
    return al.pooled_alignment(np.array(grids), np.array(counts)).residual_px


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("root", type=Path)
    ap.add_argument("--shift-px", type=int, default=4)
    args = ap.parse_args()
    bounds = release_options({})["qa"]["max_alignment_px"]
    s = args.shift_px
    shifts = ((0, 0), (s, 0), (-s, 0), (0, s), (0, -s))
    print("| row | camera | true displacement: mean (x, y) / mean length (px) | "
          + " | ".join(f"residual, depth moved {sh} (px)" for sh in shifts) + " |")
    print("|---|---|---|" + "---|" * len(shifts))
    for truth_json in sorted((args.root / "data" / "synthetic").glob("*/truth.json")):
        rec = truth_json.parent.name
        export = args.root / "work" / rec / "export"
        if not export.is_dir():
            print(f"{rec}: not exported", file=sys.stderr)
            continue
        truth = json.loads(truth_json.read_text())
        calib = json.loads((export / layout.CALIBRATION).read_text())
        calib = calib.get("cameras", calib)
        for cam in ("davis", "evk4"):
            files = sorted(export.glob(layout.sample_files_glob(cam)))
            mean, length = true_displacement(files, calib, truth, cam)
            cells = []
            for sh in shifts:
                r = residual(files, sh)
                cells.append("n/a" if r is None else
                             f"{r:.2f}{' FLAG' if r > bounds[cam] else ''}")
            print(f"| {rec} | {cam} | ({mean[0]:+.2f}, {mean[1]:+.2f}) / {length:.2f} | "
                  + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
