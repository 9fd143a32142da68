"""The ``mmid synth`` command: synthetic recordings of the rig with ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path


def _cli(args: argparse.Namespace) -> int:
    from mmid.synth import config_section, row_spec, run_synth

    # the options as a sequence-sheet row gives them, over the config's synth section
    row = {"seed": args.seed, "environment": args.environment, "lighting": args.lighting,
           "source": f"synth:{args.format}"}
    row.update({k: getattr(args, k) for k in ("activity", "lights", "recorder")
                if getattr(args, k)})
    spec = row_spec(config_section(args.config), row, args.id)
    if args.duration is not None:
        spec["duration_s"] = args.duration
    if args.trajectory:
        spec["trajectory"] = {**spec.get("trajectory", {}), "mode": args.trajectory}
    out = Path(args.out_dir)
    run_synth(spec, Path(args.rig), out / "bag", out / "truth.npz", out / "truth.json")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("synth", help="synthesise a recording of the rig with ground truth",
                              description="Synthetic recordings of the rig with ground truth.")
    p.add_argument("--id", required=True, help="recording id (names the ROS 1 bag file)")
    p.add_argument("--seed", type=int, required=True)
    # checked (and named in the error) when the spec is resolved: the lists live in mmid.synth
    p.add_argument("--environment", default="corridor", help="corridor, office, ... (default corridor)")
    p.add_argument("--lighting", default="bright", help="bright, dim, ... (default bright)")
    p.add_argument("--format", default="ros1", help="bag format: ros1, ... (default ros1)")
    p.add_argument("--config", type=Path, help="config.yaml whose 'synth' section to use")
    p.add_argument("--rig", default="calibration/rig.yaml", help="rig description")
    p.add_argument("--duration", type=float, help="override duration_s")
    p.add_argument("--activity", help="static or people (the sheet's activity column)")
    p.add_argument("--lights", help="the sheet's lights cell, e.g. 'flicker=0.15;switch_s=2,3.2'")
    p.add_argument("--recorder", help="the sheet's recorder cell, e.g. 'color=jpeg;depth=png'")
    p.add_argument("--trajectory", choices=["walk", "teleop"], help="override trajectory.mode")
    p.add_argument("out_dir", help="writes OUT_DIR/bag/, OUT_DIR/truth.npz, OUT_DIR/truth.json")
    p.set_defaults(func=_cli)
