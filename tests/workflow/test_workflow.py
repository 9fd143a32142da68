"""The real workflow, end to end, on tiny synthetic recordings: `snakemake release` as typed.

One build (module-scoped) serves every check here: each stage's outputs exist, the release
verifies with `mmid verify` and `sha256sum -c`, and the baseline's tables are the last step.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.tiny_release import tiny_config, tiny_sheet

from mmid.cpu_level import is_x86_64
from mmid.release import verify_release

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent

pytestmark = pytest.mark.slow

TINY_CONFIG = tiny_config(f"{ROOT}/calibration/rig.yaml")
TINY_SHEET = tiny_sheet()


def snakemake(workdir: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    cmd = [str(BIN / "snakemake"), "--snakefile", str(ROOT / "Snakefile"),
           "--directory", str(workdir), "--cores", "2", *args]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed:\n{r.stdout[-4000:]}\n{r.stderr[-8000:]}")
    return r


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    workdir = tmp_path_factory.mktemp("tiny_release")
    (workdir / "config.yaml").write_text(TINY_CONFIG)
    (workdir / "sequences.tsv").write_text(TINY_SHEET)
    snakemake(workdir, "release")
    return workdir


def test_every_stage_produced_its_outputs(built: Path):
    for rec in ("t_corridor", "t_office", "t_classroom"):
        assert (built / "data/synthetic" / rec / "truth.npz").exists()
        assert (built / "work" / rec / "ingest/report.json").exists()
        assert (built / "work" / rec / "sync.json").exists()
        # the reprojected arrays are temp(): gone once render has read them
        assert not (built / "work" / rec / "aligned").exists()
        for cam in ("davis", "evk4"):
            rendered = built / "work" / rec / "render" / cam
            assert (rendered / "files.json").exists()
            with np.load(rendered / "000000.npz") as z:
                assert z.files == ["depth", "rgb", "support", "frame_shape", "acc", "sae",
                                   "behi", "tencode", "eros", "voxel"]
    # the recording through image_transport: its frames kept as recorded, not stacked
    frames = built / "work" / "t_classroom" / "ingest" / "frames"
    for stream in ("d435i_color", "d435i_depth"):
        assert (frames / "recorded" / f"{stream}.parquet").exists()
        assert not (frames / f"{stream}.npy").exists()
    assert (built / "work" / "t_office" / "ingest" / "frames" / "d435i_color.npy").exists()


def test_sync_matches_the_truth(built: Path):
    # Mapping error over the whole recording, against the clocks the synthesis used.
    for rec in ("t_corridor", "t_office", "t_classroom"):
        truth = json.loads((built / "data/synthetic" / rec / "truth.json").read_text())
        sync = json.loads((built / "work" / rec / "sync.json").read_text())
        t = np.linspace(truth["t0_us"], truth["t1_us"], 7)
        for cam, bound_us in (("davis", 200.0), ("evk4", 1000.0)):
            est, true = sync["clocks"][cam], truth["clocks"][cam]
            t_sensor = (t - true["offset_us"]) / (1 + true["drift"])
            err = est["offset_us"] + (1 + est["drift"]) * t_sensor - t
            assert np.abs(err).max() <= bound_us, (rec, cam, err)


def test_a_rig_sessions_recordings_share_one_drift_and_one_calibration(built: Path):
    sync = {rec: json.loads((built / "work" / rec / "sync.json").read_text())["clocks"]
            for rec in ("t_corridor", "t_office", "t_classroom")}
    for cam in ("davis", "evk4"):
        office, classroom = sync["t_office"][cam], sync["t_classroom"][cam]
        assert office["drift"] == classroom["drift"]
        assert office["offset_us"] != classroom["offset_us"]
        session = office["evidence"]["session_drift"]
        assert session["used"] and session["pooled"] == ["t_classroom", "t_office"]
        assert "session_drift" not in sync["t_corridor"][cam]["evidence"]
    # a session of one: sync.json is the measurement as it was
    assert (built / "work/t_corridor/sync.json").read_bytes() == \
        (built / "work/t_corridor/sync_measured.json").read_bytes()
    assert (built / "work/calib/tiny_rig/calibration.json").exists()
    assert not (built / "work/calib/t_office").exists()
    qa = (built / "release/0.0.1-tiny/qa.md").read_text()
    assert "| tiny_rig | t_classroom, t_office | davis | " in qa
    assert "| t_corridor | t_corridor |" not in qa


def test_release_verifies(built: Path):
    release = built / "release/0.0.1-tiny"
    assert verify_release(release) == []
    if shutil.which("sha256sum"):
        r = subprocess.run(["sha256sum", "-c", "--quiet", "SHA256SUMS"], cwd=release,
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([str(BIN / "mmid"), "verify", str(release)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_baseline_is_the_final_step(built: Path):
    base = built / "release/0.0.1-tiny/baseline"
    assert (base / "metrics.csv").exists()
    assert (base / "tables.md").read_text().count("|") > 20
    # nothing is left to do: the release target is complete
    r = snakemake(built, "release", "--dry-run")
    assert "Nothing to be done" in r.stdout + r.stderr


def test_raw_recordings_untouched_and_rerun_is_a_no_op(built: Path):
    bag = built / "data/synthetic/t_corridor/bag"
    before = {p: p.stat().st_mtime_ns for p in bag.rglob("*") if p.is_file()}
    r = snakemake(built, "data", "--dry-run")
    assert "Nothing to be done" in r.stdout + r.stderr
    after = {p: p.stat().st_mtime_ns for p in bag.rglob("*") if p.is_file()}
    assert before == after


def test_an_export_option_changed_reruns_export_not_the_temp_reprojection(built: Path,
                                                                          tmp_path: Path):
    # the aligned arrays are temp(): export reads render's copy of their table, so an
    # export-only change must not bring back reproject (2.3 GB a native recording) and render
    extra = tmp_path / "export.yaml"
    extra.write_text("export: {zstd_level: 5}\n")
    r = snakemake(built, "data", "--dry-run", "--configfile", str(built / "config.yaml"),
                  str(extra))
    out = r.stdout + r.stderr
    assert "rule export:" in out, out[-3000:]
    assert "rule reproject:" not in out and "rule render:" not in out, out[-3000:]
    # a render option does bring it back: render needs the arrays
    extra.write_text("render: {eros_k: 5}\n")
    r = snakemake(built, "data", "--dry-run", "--configfile", str(built / "config.yaml"),
                  str(extra))
    assert "rule reproject:" in r.stdout + r.stderr


def test_an_excluded_recording_leaves_its_rig_session(built: Path, tmp_path: Path):
    # t_office excluded (say sync refused it): t_classroom's drift and the session's
    # calibration are pooled without it, and nothing of t_office is asked for any more
    extra = tmp_path / "exclude.yaml"
    extra.write_text("release: {exclude: [t_office]}\n")
    r = snakemake(built, "data", "--dry-run", "--configfile", str(built / "config.yaml"),
                  str(extra))
    out = r.stdout + r.stderr
    assert "rule sync_session:" in out and "rule calibrate:" in out, out[-3000:]
    assert "rec=t_office" not in out, out[-3000:]
    # the job's own input line (the dry run prints the jobs back to back)
    calibrate = re.search(r"rule calibrate:\n\s+input: ([^\n]*)", out)
    assert calibrate, out[-3000:]
    assert "work/t_classroom/ingest" in calibrate[1] and "t_office" not in calibrate[1]
    # asked for by name, the excluded recording still builds: its drift pooled with its old
    # mates' measurements (its calibration is the session's, made without it)
    r = snakemake(built, "work/t_office/sync.json", "--dry-run", "--forcerun", "sync_session",
                  "--configfile", str(built / "config.yaml"), str(extra))
    job = re.search(r"rule sync_session:\n\s+input: ([^\n]*)", r.stdout)
    assert job, r.stdout[-3000:]
    assert "work/t_classroom/sync_measured.json" in job[1]
    assert "work/t_office/sync_measured.json" in job[1]


# Run in a fresh process: re-deflates every sample file named on stdin from its own arrays,
# with the members the file deflated and the release's level, and prints the bytes' SHA-256.
_REDEFLATE = """
import hashlib, sys, zipfile
import numpy as np
from mmid.formats.npz import npz_bytes
level = int(sys.argv[1])
for path in sys.stdin.read().split():
    with zipfile.ZipFile(path) as zf:
        deflated = [i.filename.removesuffix(".npy") for i in zf.infolist()
                    if i.compress_type == zipfile.ZIP_DEFLATED]
    with np.load(path) as z:
        arrays = {name: z[name] for name in z.files}
    print(path, hashlib.sha256(npz_bytes(arrays, deflated, level)).hexdigest())
"""


def test_every_sample_deflates_to_its_own_bytes_in_other_processes(built: Path):
    from mmid.config import load_config
    from mmid.formats.files import sha256_file

    level = load_config(built / "config.yaml")["export"]["deflate_level"]
    samples = sorted(str(p) for p in (built / "release/0.0.1-tiny").rglob("samples/*/*.npz"))
    assert len(samples) > 100
    runs = [subprocess.run([sys.executable, "-c", _REDEFLATE, str(level)],
                           input="\n".join(samples), capture_output=True, text=True, check=True)
            for _ in range(2)]
    first, second = (dict(line.split() for line in r.stdout.splitlines()) for r in runs)
    assert first == second
    assert first == {p: sha256_file(p) for p in samples}  # and the release's own bytes


@pytest.mark.skipif(not is_x86_64(), reason="the level is defined for x86-64")
def test_every_job_ran_at_the_cpu_level(built: Path):
    """Each stage's log says its libraries were held to mmid.cpu_level's level, so another
    machine of the architecture builds the same bytes."""
    logs = sorted((built / "logs").rglob("*.log"))
    stages = {p.relative_to(built / "logs").parts[0] for p in logs}
    assert {"synth", "ingest", "sync", "calibrate", "reproject", "render", "export",
            "baseline"} <= stages
    for p in logs:
        assert "CPU level x86-64-v3" in p.read_text(errors="replace"), p
