"""The SLURM profile: a dry run of the workflow through the executor plugin."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers.release_harness import HARNESS, _setup

ROOT = Path(__file__).resolve().parents[2]
PROFILE = ROOT / "profiles" / "slurm"


def test_profile_is_a_slurm_executor_profile():
    cfg = yaml.safe_load((PROFILE / "config.yaml").read_text())
    assert cfg["executor"] == "slurm"
    assert cfg["default-resources"]["mem_mb"] > 0 and cfg["default-resources"]["runtime"] > 0
    assert cfg["rerun-incomplete"] is True


@pytest.mark.slow
def test_dry_run_with_the_slurm_profile(tmp_path):
    pytest.importorskip("snakemake_executor_plugin_slurm",
                        reason="snakemake-executor-plugin-slurm is not installed")
    assert "rule upstream" in HARNESS
    _setup(tmp_path, ["rec_a", "rec_b"])
    r = subprocess.run([str(Path(sys.executable).parent / "snakemake"), "-n", "--profile",
                        str(PROFILE)], cwd=tmp_path, capture_output=True, text=True,
                       timeout=120)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    assert "release_data" in out and "export" in out
    assert "mem_mb=2048" in out  # the rules' declared resources reach the scheduler
