"""A built tree's synthetic rows against their truth: the bounds of issue 19, item 4.

    .venv/bin/python benchmarks/bench_truth.py ROOT [ROOT ...]

ROOT is a project tree after ``snakemake data`` (its work/{rec}/export and
data/synthetic/{rec}/truth.json/.npz). Per row and event camera, one table line:

- clock: the sync mapping's error against the true clock, largest over the recording and at
  its first and last microsecond (us); its drift's error (ppm) and what pinned the drift
  (``drift_from``: windows, prior, session, session with one clock);
- rotation: the angle between the calibrated and the true camera rotation (deg), and what it
  moves a pixel at the recording's resolution (px: the bound at a reduced resolution);
- depth: the released samples' depth against the depth rendered in the camera at the same
  time (truth ``depth_{cam}``), median relative error over the pixels valid in both, on the
  static pixels and on those that see a moving person (truth ``dynamic_{cam}``);
- depth edges: how far the true extrinsic moves the samples' depth edges from where the
  calibrated one put them (mean length, px; ``bench_release_qa.true_displacement``).

Each figure is marked FAIL past its bound (clock DAVIS 200 / EVK4 1000 us; rotation 0.1 deg at
the camera's native resolution, else DAVIS 0.5 / EVK4 1 px; depth 1 %; depth edges DAVIS 0.5 /
EVK4 1 px).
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
import pyarrow.parquet as pq
from bench_release_qa import true_displacement

from mmid.dataset import read_sample
from mmid.formats import release_layout as layout
from mmid.rig import rotation_angle_deg

BOUNDS = {"clock_us": {"davis": 200.0, "evk4": 1000.0}, "rotation_deg": 0.1,
          "rotation_px": {"davis": 0.5, "evk4": 1.0}, "depth_rel": 0.01,
          "edge_px": {"davis": 0.5, "evk4": 1.0}}


def clock_errors(sync: dict, truth: dict, cam: str) -> tuple[float, float, float]:
    """(largest, at the start, at the end) |error| of the mapping, us."""
    t = np.linspace(truth["t0_us"], truth["t1_us"], 201)
    est, true = sync["clocks"][cam], truth["clocks"][cam]
    t_sensor = (t - true["offset_us"]) / (1 + true["drift"])
    err = np.abs(est["offset_us"] + (1 + est["drift"]) * t_sensor - t)
    return float(err.max()), float(err[0]), float(err[-1])


def depth_errors(export: Path, truth_npz, cam: str) -> tuple[float | None, float | None, int]:
    """Median relative depth error on static and on dynamic pixels, and the dynamic count."""
    index = pq.read_table(export / "samples" / f"{cam}.parquet").to_pydict()
    t_truth = truth_npz["depth_t_ref"]
    truth_d, dyn = truth_npz[f"depth_{cam}"], truth_npz.get(f"dynamic_{cam}")
    rel_s, rel_d = [], []
    for i, (t, name) in enumerate(zip(index["t_ref"], index["file"], strict=True)):
        if i % 5:
            continue  # every fifth sample: plenty of pixels, a fifth of the reading
        k = int(np.searchsorted(t_truth, t))
        if k >= t_truth.size or t_truth[k] != t:
            continue
        d = read_sample(export / "samples" / cam / Path(name).name, ["depth"])["depth"]
        d = d.astype(np.float64)
        g = truth_d[k].astype(np.float64)
        ok = (d > 0) & (g > 0)
        rel = np.abs(d - g) / np.where(g > 0, g, 1.0)
        moving = dyn[k] if dyn is not None else np.zeros_like(ok)
        rel_s.append(rel[ok & ~moving])
        rel_d.append(rel[ok & moving])
    s, dd = np.concatenate(rel_s), np.concatenate(rel_d)
    return (float(np.median(s)) if s.size else None,
            float(np.median(dd)) if dd.size else None, int(dd.size))


def _mark(value: float | None, bound: float, fmt: str) -> str:
    if value is None:
        return "n/a"
    return f"{value:{fmt}}{' FAIL' if value > bound else ''}"


def drift_cell(sync: dict, truth: dict, cam: str) -> str:
    """The mapping's drift error against the true drift (ppm) and what it came from."""
    est, true = sync["clocks"][cam], truth["clocks"][cam]
    how = (est.get("evidence") or {}).get("drift_from", "-")
    return f"{(float(est['drift']) - float(true['drift'])) * 1e6:+.2f} ({how})"


def report(root: Path) -> list[str]:
    lines = []
    for truth_json in sorted((root / "data" / "synthetic").glob("*/truth.json")):
        rec = truth_json.parent.name
        export = root / "work" / rec / "export"
        if not export.is_dir():
            print(f"{root}: {rec}: not exported", file=sys.stderr)
            continue
        truth = json.loads(truth_json.read_text())
        spec = truth["spec"]
        lights = truth.get("lights") or {}
        kind = ("people" if truth.get("people") else "static") + (
            f", session {spec['rig_session']}" if spec.get("rig_session") else "") + (
            f", flicker {lights['amplitude']:g} at {lights['flicker_hz']:g} Hz"
            if lights.get("amplitude") else "") + (
            f", lights switched at {lights['switch_s']} s" if lights.get("switch_s") else "")
        sync = json.loads((export / "sync.json").read_text())
        calib = json.loads((export / layout.CALIBRATION).read_text())
        calib = calib.get("cameras", calib)
        with np.load(truth_json.with_suffix(".npz")) as z:
            truth_npz = {k: z[k] for k in z.files if k.startswith(("depth_", "dynamic_"))}
        for cam in ("davis", "evk4"):
            worst, start, end = clock_errors(sync, truth, cam)
            r_est = np.array(calib[cam]["T_cam_ref"])[:3, :3]
            r_true = np.array(truth["T_cam_ref"][cam])[:3, :3]
            rot = rotation_angle_deg(r_est @ r_true.T)
            rot_px = float(np.array(calib[cam]["K"])[0][0] * np.deg2rad(rot))
            if float(spec["scale"][cam]) == 1.0:
                rot_cell = f"{_mark(rot, BOUNDS['rotation_deg'], '.3f')} ({rot_px:.2f} px)"
            else:
                rot_cell = f"{rot:.3f} ({_mark(rot_px, BOUNDS['rotation_px'][cam], '.2f')} px)"
            files = sorted(export.glob(layout.sample_files_glob(cam)))
            _, edge = true_displacement(files, calib, truth, cam)
            static, dynamic, n_dyn = depth_errors(export, truth_npz, cam)
            lines.append(
                f"| {rec} | {spec['environment']}, {spec['lighting']}, {kind}, "
                f"{spec['duration_s']:g} s, seed {spec['seed']} | {cam} "
                f"| {_mark(worst, BOUNDS['clock_us'][cam], '.0f')} ({start:.0f} / {end:.0f}) "
                f"| {drift_cell(sync, truth, cam)} | {rot_cell} "
                f"| {_mark(None if static is None else 100 * static, 100 * BOUNDS['depth_rel'], '.2f')} "
                f"| {_mark(None if dynamic is None else 100 * dynamic, 100 * BOUNDS['depth_rel'], '.2f')}"
                f" ({n_dyn:,} px) | {_mark(edge, BOUNDS['edge_px'][cam], '.2f')} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("roots", type=Path, nargs="+")
    args = ap.parse_args()
    print("| row | recording | camera | clock error, largest (start / end) us "
          "| drift error ppm (from) | rotation error deg (px) | depth error, static pixels % "
          "| depth error, people's pixels % | depth-edge error px |\n"
          "|---|---|---|---|---|---|---|---|---|")
    for root in args.roots:
        for line in report(root):
            print(line, flush=True)


if __name__ == "__main__":
    main()
