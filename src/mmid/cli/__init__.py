"""mmid: each stage of the dataset pipeline as a command (the workflow runs the same code).

Each stage's commands are in ``mmid.cli.<stage>``: ``add_cli(subparsers)`` registers them and
sets ``func`` to a callable taking the parsed arguments and returning an exit code. Those
modules import only the standard library at import time and their stage when the command
runs, so ``mmid --help`` works on the base install (numpy and pyarrow) and a command whose
extra is missing says which one to install.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys

from mmid import __version__
from mmid.cpu_level import pin_environment, require_pinned
from mmid.errors import CpuLevelUnmet, MissingDependency, MmidError

# Modules that contribute subcommands, in the order `mmid --help` lists them.
STAGE_MODULES = tuple(f"mmid.cli.{stage}" for stage in (
    "synth", "ingest", "sync", "calibrate", "reproject", "render", "export", "release",
    "baseline"))

# The extra that brings each third-party module a command may import.
EXTRA_OF = {
    "torch": "baseline",
    **{m: "pipeline" for m in (
        "rosbags", "mcap", "cv2", "scipy", "snakemake", "zstandard", "numba", "llvmlite",
        "yaml", "jsonschema", "matplotlib", "threadpoolctl", "isal", "deflate", "lz4")},
}


def _config_command(args: argparse.Namespace) -> int:
    from mmid.config import load_config, load_sequences
    from mmid.formats.files import dumps_json

    cfg = load_config(args.config)
    rows = load_sequences(args.sequences or cfg["sequences"])
    if args.show:
        print(dumps_json(cfg), end="")
    else:
        print(f"{args.config}: valid; {len(rows)} recordings in {args.sequences or cfg['sequences']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mmid", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mmid {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    cfg = sub.add_parser("config", help="validate config.yaml and the sequence sheet")
    cfg.add_argument("--config", default="config.yaml", help="config file (default config.yaml)")
    cfg.add_argument("--sequences", help="sequence sheet (default: the config's)")
    cfg.add_argument("--show", action="store_true", help="print the resolved config, defaults in")
    cfg.set_defaults(func=_config_command)
    for name in STAGE_MODULES:
        importlib.import_module(name).add_cli(sub)
    return parser


def missing_dependency(exc: ModuleNotFoundError, command: str) -> MissingDependency:
    """The typed error for a command whose optional extra is not installed."""
    top = (exc.name or "").split(".")[0]
    extra = EXTRA_OF.get(top)
    if extra is None:
        raise exc
    return MissingDependency(f"mmid {command} needs the '{extra}' extra (module {top!r} is "
                             f"not installed): pip install 'mmid[{extra}]'")


def main(argv: list[str] | None = None) -> int:
    # before any command imports numpy: the libraries held to mmid's CPU level; a machine
    # below it is told so by require_pinned when a command runs (--help still works)
    with contextlib.suppress(CpuLevelUnmet):
        pin_environment()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        require_pinned()
        try:
            return int(args.func(args) or 0)
        except ModuleNotFoundError as exc:
            raise missing_dependency(exc, args.command) from exc
    except MmidError as exc:
        print(f"mmid {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
