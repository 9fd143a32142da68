"""mmid: each stage of the dataset pipeline as a command (the workflow runs the same code).

Each subcommand is defined next to its stage.

Every stage module exposes ``add_cli(subparsers)``, which registers its subcommand(s) and sets
``func`` to a callable taking the parsed arguments and returning an exit code.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from mmid import __version__
from mmid.errors import MmidError

# Modules that contribute subcommands, in the order `mmid --help` lists them.
STAGE_MODULES = (
    "mmid.synth",
    "mmid.ingest",
    "mmid.sync",
    "mmid.calibrate",
    "mmid.reproject",
    "mmid.render",
    "mmid.export",
    "mmid.release",
    "mmid.baseline",
)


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
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        add_cli = getattr(module, "add_cli", None)
        if add_cli is not None:
            add_cli(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except MmidError as exc:
        print(f"mmid {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
