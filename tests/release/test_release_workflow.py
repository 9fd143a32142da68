"""The export/publish/release rules under Snakemake: incremental, reproducible, safe.

The harness workflow includes the project's common.smk, export.smk and release.smk and stands
in for the upstream stages with one rule that writes their outputs (the contract's layout),
so these properties are tested whatever state the other stages are in. A last test runs
the real Snakefile's dry run once every rule file exists."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from helpers.release_harness import (
    CONFIG,
    README_COMMAND,
    ROOT,
    SNAKEMAKE,
    _assert_same_release,
    _build,
    _jobs,
    _raw_hashes,
    _setup,
    _smk,
)
from helpers.small_fs import fill, small_fs

from mmid.buildlock import stale_locks
from mmid.formats.files import sha256_file


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("wf") / "a"
    _setup(d, ["rec_a", "rec_b"])
    before = _raw_hashes(d)
    _smk(d)
    return d, before


def test_build_verifies_and_leaves_raw_untouched(built):
    d, before = built
    rel = d / "release" / "0.0.1"
    r = subprocess.run(["sha256sum", "--quiet", "-c", "SHA256SUMS"], cwd=rel,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    from mmid.release import verify_release
    assert verify_release(rel) == []
    assert _raw_hashes(d) == before
    # published files are hard links of the exports (no copy of the data)
    a = rel / "recordings" / "rec_a" / "events" / "davis.parquet"
    assert a.stat().st_ino == (d / "work" / "rec_a" / "export" / "events" / "davis.parquet") \
        .stat().st_ino
    assert (d / "work" / "report" / "rec_a" / "sync.png").is_file()
    r = subprocess.run([SNAKEMAKE, "--report", "report.html"], cwd=d, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    html = (d / "report.html").read_text(errors="replace")
    assert "rec_a" in html and "stats.png" in html


def test_touching_raw_rebuilds_nothing_adding_a_row_rebuilds_only_it(built):
    d, _ = built
    # Bring the aggregate up to date first: config sections other engineers add to the shared
    # checkout meanwhile are (rightly) params of the aggregate, so a schema landing between
    # the two calls gets one more try; a touch that rebuilds would fail all of them.
    for _ in range(3):
        _smk(d)
        os.utime(d / "raw" / "rec_a.bag")
        if _jobs(d) == {}:
            break
    assert _jobs(d) == {}, _jobs.last_output[-3000:]
    _setup(d, ["rec_a", "rec_b", "rec_new"])
    assert _jobs(d) == {"upstream": 1, "export": 1, "publish": 1, "qa_figures": 1,
                        "release_data": 1, "data": 1}, _jobs.last_output[-3000:]
    # A release-wide setting reaches the aggregate only.
    _setup(d, ["rec_a", "rec_b"], extra_config="release:\n  license: mit\n")
    assert _jobs(d) == {"release_data": 1, "data": 1}, _jobs.last_output[-3000:]
    _setup(d, ["rec_a", "rec_b"])


def _start(d: Path) -> subprocess.Popen:
    """The README's command in ``d``, in a process group of its own (as a terminal runs it)."""
    return subprocess.Popen([SNAKEMAKE, *README_COMMAND], cwd=d, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _when_exporting(d: Path, rec: str, proc: subprocess.Popen) -> bool:
    """Wait until ``rec``'s export runs with part of its output written aside."""
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if list((d / "work" / rec).glob(".export.tmp-*")):
            time.sleep(0.05)
            return True
        time.sleep(0.02)
    return False


def _leftovers(d: Path) -> list[Path]:
    return [p for p in (d / "work").rglob("*.tmp-*")] + \
        [p for p in (d / "release").rglob("*.tmp-*")]


def test_two_clean_builds_and_a_killed_build_give_the_same_sums(built, tmp_path):
    d, _ = built
    recs = ["rec_a", "rec_b"]
    b = tmp_path / "b"
    _setup(b, recs)
    _smk(b)
    _assert_same_release(d, b)

    # The uninterrupted build; the same command typed again while it runs is refused, and
    # takes nothing of the running build with it.
    c = tmp_path / "c"
    _setup(c, ["rec_big"])
    running = _start(c)
    assert _when_exporting(c, "rec_big", running), "the export job was never caught running"
    os.killpg(running.pid, signal.SIGSTOP)  # held mid-export while the second command runs
    try:
        second = _build(c, check=False)
    finally:
        os.killpg(running.pid, signal.SIGCONT)
    assert second.returncode != 0
    assert "cannot be locked" in second.stdout + second.stderr
    assert running.wait(timeout=300) == 0
    assert (c / "release" / "0.0.1" / "SHA256SUMS").is_file()

    # A power loss inside the heavy export of a big recording: every process of the build
    # killed with SIGKILL, then the README's command again, exactly as typed.
    k = tmp_path / "k"
    _setup(k, ["rec_big"])
    proc = _start(k)
    killed = _when_exporting(k, "rec_big", proc)
    if killed:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert killed, "the export job was never caught running"
    assert not (k / "work" / "rec_big" / "export").exists()
    assert not (k / "release" / "0.0.1" / "SHA256SUMS").exists()
    # What refused the same command twice before: Snakemake's mark of the killed job's
    # output as incomplete, and its lock files.
    assert list((k / ".snakemake" / "incomplete").iterdir())
    assert stale_locks(k)
    r = _build(k)
    assert "lock files a killed build left" in r.stderr
    assert _leftovers(k) == []
    assert stale_locks(k) == []
    _assert_same_release(k, c)


def test_a_disk_that_fills_mid_build_names_the_output_and_a_rerun_completes(built, tmp_path):
    d_clean, _ = built
    with small_fs(tmp_path / "fs", 16) as fs:
        d = fs / "wf"
        _setup(d, ["rec_a", "rec_b"])
        # Everything before the exports first, then the disk fills up while they write.
        figures = [f"work/report/{r}/event_rate.png" for r in ("rec_a", "rec_b")]
        subprocess.run([SNAKEMAKE, "--cores", "2", *figures], cwd=d, check=True,
                       capture_output=True, timeout=300)
        # Less than the two exports write, more than Snakemake's own files need meanwhile
        # (measured: with 100-200 kB left both exports stop at a full disk).
        filler = fill(fs, 150_000)
        r = _build(d, check=False)
        out = r.stdout + r.stderr
        assert r.returncode != 0
        named = [ln for ln in out.splitlines() if "mmid.errors.DiskFull: " in ln]
        assert named, out[-3000:]
        assert all("work/rec_" in ln and f"no space left on {fs}" in ln for ln in named), named
        # nothing half-written: no temporaries, and an export there is one that completed
        assert _leftovers(d) == []
        for export in (d / "work").glob("rec_*/export"):
            listed = json.loads((export / "files.json").read_text())
            assert all(sha256_file(export / f) == e["sha256"] for f, e in listed.items())
        assert not (d / "release" / "0.0.1" / "SHA256SUMS").exists()
        # Space freed, the same command again: the release a clean build makes.
        filler.unlink()
        _build(d)
        _assert_same_release(d, d_clean)


def test_keep_going_with_a_bad_recording(tmp_path):
    d = tmp_path / "kg"
    _setup(d, ["rec_a", "rec_bad"], bad=("rec_bad",))
    r = _smk(d, "--keep-going", check=False)
    assert r.returncode != 0
    assert "rec_bad" in r.stdout + r.stderr
    rel = d / "release" / "0.0.1"
    assert (rel / "recordings" / "rec_a" / "files.json").is_file()
    assert not (rel / "recordings" / "rec_bad").exists()
    assert not (rel / "SHA256SUMS").exists()  # no release that silently lacks a recording
    # Excluding the failed recording releases the others, and records nothing from it.
    (d / "config.yaml").write_text(CONFIG + "release:\n  exclude: [rec_bad]\n")
    _smk(d)
    sums = (rel / "SHA256SUMS").read_text()
    assert "rec_bad" not in sums and "recordings/rec_a/" in sums
    assert "rec_bad" in (rel / "qa.md").read_text()  # the exclusion is stated


def test_real_workflow_dry_run_lists_one_recordings_jobs(tmp_path):
    sheet = (ROOT / "sequences.tsv").read_text().splitlines()
    header, rows = sheet[0], [s for s in sheet[1:] if s.strip()]
    cols = header.split("\t")
    new = dict.fromkeys(cols, "")
    new.update(id="syn_extra", source="synth:ros1", environment="office", lighting="dim",
               seed="99")
    (tmp_path / "seq.tsv").write_text("\n".join([header, *rows[:1],
                                                 "\t".join(new[c] for c in cols)]) + "\n")
    (tmp_path / "one.tsv").write_text("\n".join([header, *rows[:1]]) + "\n")

    def jobs(sheet_path: Path) -> dict[str, int]:
        cfg = tmp_path / f"{sheet_path.stem}.yaml"
        cfg.write_text(f"sequences: {sheet_path}\nwork_dir: {tmp_path}/work\n"
                       f"release_dir: {tmp_path}/release\n")
        return _jobs(ROOT, "data", "--configfile", str(cfg))

    one, two = jobs(tmp_path / "one.tsv"), jobs(tmp_path / "seq.tsv")
    per_rec = {r: two.get(r, 0) - one.get(r, 0) for r in two}
    assert per_rec.get("export") == 1 and per_rec.get("publish") == 1
    assert two.get("release_data") == 1
    assert all(v in (0, 1) for v in per_rec.values()), per_rec

