"""File one benchmark run's notes in benchmarks/history/<stage>.md.

BENCHMARKS.md is kept by hand: one page of the current figures, each with its command and
commit. The dated notes of every run go to benchmarks/history/<stage>.md. This runs a benchmark
command, shows its output as it comes, and files it on that page under a heading naming the UTC
time, the commit (and whether the tree had uncommitted changes) and the load average before and
after, newest first (just after the page's introduction). Nothing is filed if the command fails.
Add the machine, what changed and how to read the figures under that heading, then update the
figure's row and commit in BENCHMARKS.md.

    .venv/bin/python benchmarks/collect.py ingest -- \\
        .venv/bin/python benchmarks/bench_ingest.py --events 20e6 --repeat 3
"""

import argparse
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HISTORY = ROOT / "benchmarks" / "history"


def _git(*args: str) -> str:
    """Output of a read-only git command in ROOT ('' where git is not there)."""
    try:
        r = subprocess.run(["git", "--no-optional-locks", *args], cwd=ROOT,
                           capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return ""
    return r.stdout.strip()


def code_version() -> str:
    """The short commit of HEAD, with a note where tracked files differ from it."""
    head = _git("rev-parse", "--short", "HEAD") or "unknown commit"
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return head + (" + uncommitted changes" if dirty else "")


def _load() -> str:
    return " / ".join(f"{v:.1f}" for v in os.getloadavg())


def run(command: list[str]) -> tuple[int, str]:
    """Run the command, echoing its stdout and stderr, and return its status and output."""
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in proc.stdout:
        sys.stdout.write(line)
        sys.stdout.flush()
        lines.append(line)
    return proc.wait(), "".join(lines)


def section(command: list[str], output: str, version: str, start: str, end: str,
            load_start: str, load_end: str) -> str:
    return (f"## Run {start}-{end} UTC (code of {version})\n\n"
            f"    {shlex.join(command)}\n\n"
            f"Load average {load_start} at the start, {load_end} at the end.\n\n"
            f"```\n{output.rstrip()}\n```\n")


def file_section(page: Path, stage: str, text: str) -> None:
    """Put a run's section on its stage page, before the page's first section."""
    old = page.read_text() if page.exists() else f"# {stage}\n"
    first = re.search(r"(?m)^## ", old)
    if first is None:
        new = old.rstrip() + "\n\n" + text
    else:
        new = old[:first.start()] + text + "\n" + old[first.start():]
    page.write_text(new)


def main() -> None:
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 usage="%(prog)s STAGE -- COMMAND [ARG ...]")
    ap.add_argument("stage", help="history page to file the run in (ingest, sync, ...)")
    ap.add_argument("--history", type=Path, default=HISTORY, help=argparse.SUPPRESS)
    args = ap.parse_args(argv[:cut])
    command = argv[cut + 1:]
    if not re.fullmatch(r"[a-z0-9_]+", args.stage):
        ap.error(f"stage {args.stage!r}: lower-case letters, digits and _ only")
    if not command:
        ap.error("no benchmark command given (after '--')")

    version, load_start = code_version(), _load()
    start = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    try:
        rc, output = run(command)
    except OSError as e:
        sys.exit(f"collect: cannot run {command[0]!r}: {e.strerror}; nothing filed")
    end, load_end = time.strftime("%H:%M", time.gmtime()), _load()
    if rc != 0:
        sys.exit(f"collect: the command exited with status {rc}; nothing filed")
    page = args.history / f"{args.stage}.md"
    file_section(page, args.stage,
                 section(command, output, version, start, end, load_start, load_end))
    print(f"collect: filed in {page}; now update the row and its commit in BENCHMARKS.md",
          file=sys.stderr)

if __name__ == "__main__":
    main()
