"""A build's hold on its working directory, so a rerun after a crash can tell stale locks.

Snakemake marks a working directory busy with files under ``.snakemake/locks/`` and removes
them on every exit it lives to see. A SIGKILL or a power loss leaves them behind, and the next
run is refused ("Directory cannot be locked") although nothing runs; the files do not say who
wrote them, so Snakemake cannot tell, and ``--unlock`` would clear a live build's locks too.

Every mmid build therefore also holds a kernel lock (``flock``) on ``.snakemake/mmid-build.lock``
for the life of its Snakemake process: shared while it runs, exclusive for the moment it
decides. The kernel drops the lock when the process dies, however it dies. A new build that can
take it exclusively knows that no build of this directory is alive, and only then removes the
lock files. A build that cannot leaves them alone: Snakemake then refuses it as before, rightly.

What the lock cannot see: a job process that outlives its Snakemake (the Snakemake process
alone killed with ``kill -9 PID``; a power loss or a killed process group ends them all), and
jobs on other machines. So a build records its executor when it starts (``note_build``), and
the locks of a build that ran its jobs on a cluster are never cleared: its jobs may still be
queued or running there, which only the cluster's queue can tell.
"""

from __future__ import annotations

import fcntl
import logging
import os
from pathlib import Path

from mmid.formats.files import read_json, write_json

log = logging.getLogger(__name__)

LOCK_FILE = "mmid-build.lock"
RECORD_FILE = "mmid-build.json"

# The open lock files of this process: closing one would drop its flock.
_HELD: list = []


def _lock_dir(workdir: Path) -> Path:
    return workdir / ".snakemake" / "locks"


def stale_locks(workdir: str | Path) -> list[Path]:
    """Snakemake's lock files in ``workdir``, sorted (whoever left them)."""
    d = _lock_dir(Path(workdir))
    return sorted(p for p in d.iterdir() if p.is_file()) if d.is_dir() else []


def note_build(workdir: str | Path, executor: str) -> None:
    """Record, as a build starts (Snakemake's ``onstart``), who runs its jobs: ``local`` or a
    cluster executor's name."""
    write_json(Path(workdir) / ".snakemake" / RECORD_FILE,
               {"executor": executor, "pid": os.getpid()})


def _last_build(workdir: Path) -> dict:
    p = workdir / ".snakemake" / RECORD_FILE
    return read_json(p) if p.is_file() else {"executor": "local", "pid": None}


def claim_workdir(workdir: str | Path = ".") -> list[Path]:
    """Hold ``workdir`` for this process's life; clear lock files a dead build left.

    Returns the lock files removed (empty when there were none, or when a live build holds
    the directory and they are its own). Call it once per Snakemake process that may lock the
    directory (the main process; not a job's subprocess, not a cluster job).
    """
    workdir = Path(workdir)
    (workdir / ".snakemake").mkdir(exist_ok=True)
    f = open(workdir / ".snakemake" / LOCK_FILE, "a+")  # noqa: SIM115 - held for the process's life
    _HELD.append(f)
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        # A live build (or a dry run) holds the directory: its lock files are its own.
        fcntl.flock(f, fcntl.LOCK_SH)
        locks = stale_locks(workdir)
        if locks:
            log.warning("%s is in use by a running build (%d lock files); leaving its locks",
                        workdir.resolve(), len(locks))
        return []
    removed = stale_locks(workdir)
    last = _last_build(workdir)
    if removed and last["executor"] != "local":
        log.warning("%s: the killed build (pid %s) ran its jobs on %s, where they may still run; "
                    "once its queue shows none, `snakemake --unlock` clears its %d lock files",
                    workdir.resolve(), last["pid"], last["executor"], len(removed))
        removed = []
    for p in removed:
        p.unlink()
    if removed:
        log.warning("%s: removed %d lock files a killed build left (no build of this "
                    "directory is running)", workdir.resolve(), len(removed))
    # Shared from here on: dry runs and reports may run beside this build, and a build
    # started meanwhile cannot take the lock exclusively, so it leaves this one's locks alone.
    fcntl.flock(f, fcntl.LOCK_SH)
    return removed


def release_workdir() -> None:
    """Drop this process's holds (for tests; a build's process holds its own until it ends)."""
    while _HELD:
        _HELD.pop().close()
