"""The ``mmid render`` command."""

from __future__ import annotations

import argparse
from pathlib import Path


def _cmd(args: argparse.Namespace) -> int:
    from mmid.config import load_config
    from mmid.render import run_render

    config = load_config(args.config)
    cameras = args.cameras or config["cameras"]
    out = Path(args.out_dir)
    figure_dir = Path(args.figure_dir) if args.figure_dir else out.parent / "qa"
    # with the aligned arrays the files are the workflow's, so the export options decide
    # them; without, they hold what is rendered
    summary = run_render(Path(args.ingest_dir), Path(args.sync_json),
                         Path(args.aligned) if args.aligned else None, out, figure_dir,
                         config.get("render", {}), cameras,
                         config.get("export", {}) if args.aligned else None)
    for cam, s in summary.items():
        print(f"{cam}: {s['samples']} samples, window {s['window_us']} us, "
              f"{s['events_read']} events read -> {out / cam}")
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("render", help="event representations for every sample window",
                              description="The render stage: every event representation for "
                                          "every sample window, in one streaming pass.")
    p.add_argument("ingest_dir", metavar="INGEST_DIR")
    p.add_argument("sync_json", metavar="SYNC_JSON")
    p.add_argument("out_dir", metavar="OUT_DIR")
    p.add_argument("--config", help="config.yaml (its render section and cameras)")
    p.add_argument("--cameras", nargs="+", choices=["davis", "evk4"],
                   help="cameras to render (default: the config's)")
    p.add_argument("--figure-dir", help="where previews go (default: OUT_DIR/../qa)")
    p.add_argument("--aligned", metavar="ALIGNED_DIR",
                   help="reproject's output: its depth and RGB go into the sample files "
                        "(without it they hold the representations only)")
    p.set_defaults(func=_cmd)
