"""The ``mmid baseline`` command."""

from __future__ import annotations

import argparse
from pathlib import Path


def _cli(args: argparse.Namespace) -> int:
    from mmid.baseline import config_section, run_baseline

    result = run_baseline(Path(args.release_dir), Path(args.out_dir), config_section(args.config))
    all_rows = [r for r in result["metrics"] if r["recording"] == "all"]
    for r in all_rows:
        print(f"{r['camera']}/{r['modality']} ({r['protocol']}: {r['split']} split, epoch "
              f"{r['reported_epoch']} of {r['epochs']}, seed {r['seed']}): rmse {r['rmse']:.4f} "
              f"ssim {r['ssim']:.4f} delta1 {r['delta1']:.3f} abs_rel {r['abs_rel']:.3f}")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("baseline", help="train and evaluate the CycleGAN baseline",
                              description="The baseline: a CycleGAN per input modality and event camera, "
                              "from the release to the tables.")
    p.add_argument("release_dir", metavar="RELEASE_DIR", help="the release, release/<version>")
    p.add_argument("out_dir", metavar="OUT_DIR", help="where the baseline folder goes")
    p.add_argument("--config", help="YAML: a config.yaml (its baseline section) or the section "
                   "(config/baseline_full.yaml: the paper's protocol, for a GPU)")
    p.set_defaults(func=_cli)

