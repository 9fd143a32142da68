"""mmid.buildlock: lock files of a dead build are cleared, a live build's never."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mmid.buildlock import claim_workdir, note_build, release_workdir, stale_locks

# A stand-in for a running build's Snakemake process: it claims the directory, writes its lock
# files as Snakemake does, and runs until killed.
_HOLDER = """
import sys, time
from pathlib import Path
from mmid.buildlock import claim_workdir
d = Path(sys.argv[1])
claim_workdir(d)
(d / ".snakemake" / "locks").mkdir(parents=True, exist_ok=True)
(d / ".snakemake" / "locks" / "0.output.lock").write_text("work/rec/export\\n")
print("holding", flush=True)
time.sleep(600)
"""


@pytest.fixture(autouse=True)
def _drop_holds():
    yield
    release_workdir()


def _hold(d: Path) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", _HOLDER, str(d)], stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "holding"
    return p


def test_a_live_builds_locks_stay_a_killed_builds_go(tmp_path):
    holder = _hold(tmp_path)
    try:
        assert claim_workdir(tmp_path) == []
        assert len(stale_locks(tmp_path)) == 1  # the live build's, left alone
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    release_workdir()  # this process's own hold would keep the directory busy
    removed = claim_workdir(tmp_path)
    assert [p.name for p in removed] == ["0.output.lock"]
    assert stale_locks(tmp_path) == []


def test_a_build_started_beside_a_claimed_one_cannot_clear_its_locks(tmp_path):
    # This process claims (as a running build does); a second claimant arrives later.
    assert claim_workdir(tmp_path) == []
    locks = tmp_path / ".snakemake" / "locks"
    locks.mkdir()
    (locks / "0.input.lock").write_text("raw/a.bag\n")
    r = subprocess.run([sys.executable, "-c",
                        "import sys; from mmid.buildlock import claim_workdir; "
                        "print(len(claim_workdir(sys.argv[1])))", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "0", r.stderr
    assert "in use by a running build" in r.stderr
    assert (locks / "0.input.lock").is_file()


def test_a_cluster_builds_locks_are_left_to_the_maintainer(tmp_path):
    (tmp_path / ".snakemake" / "locks").mkdir(parents=True)
    (tmp_path / ".snakemake" / "locks" / "0.output.lock").write_text("x\n")
    note_build(tmp_path, "slurm")
    assert claim_workdir(tmp_path) == []
    assert len(stale_locks(tmp_path)) == 1
    release_workdir()
    note_build(tmp_path, "local")
    assert len(claim_workdir(tmp_path)) == 1

