"""Synthetic recordings of the rig with ground truth (``mmid synth``).

``make_arrays(spec, rig)`` synthesises a recording in memory (every stream plus its truth);
``run_synth(spec, rig_path, bag_dir, truth_npz, truth_json)`` writes it as a bag recorded by
the real drivers' topics and types, with ``truth.npz`` / ``truth.json`` beside it, its long
arrays spilled to a scratch directory beside the bag meanwhile (``mmid.synth.spill``), so its
memory does not grow with the duration; ``rays_cast_millions(spec, rig)`` is what its time
grows with (a cluster's runtime request scales by it). The pieces
are pure and usable alone: ``trajectory.make_trajectory`` (pose, angular velocity and
acceleration as functions of time), ``imu.simulate_imu``, ``clocks.Clock``/``draw_clocks``,
``events.step_events`` (the contrast-threshold model), ``scene.render`` (ray casting),
``people.draw_people``/``parts_at`` (walking figures) and ``lights.Lights`` (flicker, switches).

A tiny recording for a test takes a second or two::

    rec = make_arrays({"id": "t", "seed": 3, "duration_s": 1.0, "scale": {"d435i_color": 0.05,
                       "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05}}, load_rig(path))
    rec.events["evk4"].t            # int64 µs in the EVK4 clock; rec.clocks["evk4"].to_ref(...)
    rec.imu["davis_imu"].samples    # gyro/accel in the DAVIS IMU frame, true times t_ref_us
    rec.truth_depth["davis"]        # (N, H, W) float32 m at rec.frames["d435i_depth"].t
    rec.dynamic["davis"]            # (N, H, W) bool: a moving person (rows with activity people)
"""

from __future__ import annotations

import logging
import shutil
import tempfile
from pathlib import Path

import yaml

from mmid.errors import ConfigError
from mmid.rig import load_rig
from mmid.synth.recording import SynthRecording, make_arrays, rays_cast_millions
from mmid.synth.spec import BAG_FORMATS, ENVIRONMENTS, LIGHTINGS, resolve_spec, row_spec
from mmid.synth.truth import write_truth
from mmid.synth.writer import topics_for, write_bag

__all__ = ["BAG_FORMATS", "ENVIRONMENTS", "LIGHTINGS", "SynthRecording", "config_section", "make_arrays", "rays_cast_millions", "resolve_spec", "row_spec", "run_synth"]

log = logging.getLogger(__name__)


def run_synth(spec: dict, rig_path: Path, bag_dir: Path, truth_npz: Path, truth_json: Path) -> None:
    """Synthesise one recording and write its bag into ``bag_dir`` and its truth files.

    ``spec`` is config["synth"] merged with the sequence row (id, seed, environment, lighting,
    bag_format). ROS 1 writes ``bag_dir/<id>.bag``; ROS 2 makes ``bag_dir`` the rosbag2
    directory. Each output is written aside and moved into place.
    """
    rig = load_rig(rig_path)
    spec = resolve_spec(spec)  # a bad spec is refused before anything is made
    bag_dir = Path(bag_dir)
    bag_dir.parent.mkdir(parents=True, exist_ok=True)
    # The long arrays wait on disk beside the bag, not in memory; a killed run's are stale.
    for stale in bag_dir.parent.glob(f".{bag_dir.name}.spill-*"):
        shutil.rmtree(stale, ignore_errors=True)
    with tempfile.TemporaryDirectory(prefix=f".{bag_dir.name}.spill-",
                                     dir=bag_dir.parent) as spill:
        rec = make_arrays(spec, rig, spill=Path(spill))
        path, counts = write_bag(rec, bag_dir)
        write_truth(rec, rig, topics_for(rec.spec), counts, Path(truth_npz), Path(truth_json))
    log.info("synth %s: wrote %s (%s) with %s", rec.spec["id"], path, rec.spec["bag_format"],
             {c: int(e.t.size) for c, e in rec.events.items()})


def config_section(path: Path | None) -> dict:
    if path is None:
        return {}
    try:
        doc = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the configuration: {exc}") from exc
    section = doc.get("synth") or {}
    if not isinstance(section, dict):
        raise ConfigError(f"{path}: key 'synth' must be a mapping")
    return section
