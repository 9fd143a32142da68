"""Bad cluster settings stop the workflow with a clear message before anything is submitted.

The check (mmid.cluster.check) against stand-in SLURM commands on PATH: ``sinfo`` and
``sacctmgr`` answer as a cluster with one ``cpu`` partition and the ``mmid`` account would (or as
an unreachable controller), and ``sbatch`` records that it was called. The workflow itself is run
with ``--executor slurm``, so the check is the one its ``onstart`` makes.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mmid.cluster import JobRequest, check_slurm, fit_problems, parse_sinfo
from mmid.cluster.check import lock_pins, parse_time_limit, require_executor_plugin
from mmid.errors import ClusterUnfit, ConfigError

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent

SINFO = "cpu*|up|2|4000|infinite|(null)\n"
UNREACHABLE = "sinfo: error: Unable to contact slurm controller (connect failure)"


def fake_slurm(tmp: Path, sinfo: str | None = SINFO, accounts: str = "mmid\n") -> Path:
    """A bin directory of stand-in SLURM commands; sbatch writes ``submitted`` when called."""
    bin_dir = tmp / "fakebin"
    bin_dir.mkdir()
    scripts = {
        "sinfo": (f"printf '%s' '{sinfo}'" if sinfo is not None
                  else f"echo '{UNREACHABLE}' >&2; exit 1"),
        "sacctmgr": f"printf '%s' '{accounts}'",
        "sbatch": f"touch {tmp / 'submitted'}; echo 'sbatch: error: fake' >&2; exit 1",
        "squeue": "exit 0",
        "sacct": "exit 0",
        "scontrol": "exit 0",
        "srun": "exit 1",
    }
    for name, body in scripts.items():
        p = bin_dir / name
        p.write_text(f"#!/bin/sh\n{body}\n")
        p.chmod(0o755)
    return bin_dir


def env_with(bin_dir: Path) -> dict[str, str]:
    return {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}"}


def job(**kw) -> JobRequest:
    base = {"job": "render (rec=a)", "partition": "cpu", "account": "mmid", "cpus": 1,
            "mem_mb": 1000, "runtime": 10}
    return JobRequest(**{**base, **kw})


# --- the pure core ------------------------------------------------------------------------------

def test_sinfo_lines_become_partitions():
    parts = parse_sinfo("cpu*|up|32|128000|2-00:00:00|(null)\n"
                        "gpu|up|16|64000|8:00:00|gpu:a100:4(S:0-1)\n"
                        "gpu|up|16|96000|8:00:00|gpu:a100:4(S:0-1)\n")
    assert parts["cpu"].default and parts["cpu"].max_minutes == 2880
    assert parts["gpu"].mem_mb == 96000 and parts["gpu"].gres == frozenset({"gpu"})
    assert not parts["gpu"].default


@pytest.mark.parametrize(("text", "minutes"), [("infinite", None), ("30", 30), ("1:30", 2),
                                                ("2:00:00", 120), ("1-00:00:00", 1440)])
def test_time_limits(text, minutes):
    assert parse_time_limit(text) == minutes


def test_a_fitting_job_has_no_problem():
    assert fit_problems([job()], parse_sinfo(SINFO), {"mmid"}) == []


@pytest.mark.parametrize(("request_", "says"), [
    ({"partition": "gpu"}, "slurm_partition 'gpu' (rule render) is not a partition of this "
                           "cluster (it has: cpu)"),
    ({"partition": None}, ""),
    ({"account": "other"}, "slurm_account 'other' (rule render) is not an account"),
    ({"cpus": 4}, "render (rec=a): 4 CPUs, more than a node of partition 'cpu' has (2)"),
    ({"mem_mb": 8000}, "render (rec=a): mem_mb=8000, more than a node of partition 'cpu' has"),
    ({"gres": "gpu:1"}, "render (rec=a): gres 'gpu:1', which no node of partition 'cpu' has"),
])
def test_each_misfit_is_named(request_, says):
    problems = fit_problems([job(**request_)], parse_sinfo(SINFO), {"mmid"})
    if not says:  # the cluster's default partition
        assert problems == []
    else:
        assert len(problems) == 1 and says in problems[0]


def test_a_missing_partition_is_reported_once_naming_its_rules():
    jobs = [job(job=f"{rule} (rec={r})", partition="gpu") for rule in ("render", "export")
            for r in "abc"]
    problems = fit_problems(jobs, parse_sinfo(SINFO), {"mmid"})
    assert problems == ["slurm_partition 'gpu' (rules render, export) is not a partition of "
                        "this cluster (it has: cpu)"]


# --- against stand-in commands -----------------------------------------------------------------

def test_an_unreachable_controller_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", env_with(fake_slurm(tmp_path, sinfo=None))["PATH"])
    with pytest.raises(ClusterUnfit, match="controller is unreachable.*Unable to contact"):
        check_slurm([job()])


def test_an_account_the_user_lacks_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", env_with(fake_slurm(tmp_path, accounts="proj1\n"))["PATH"])
    with pytest.raises(ClusterUnfit, match="slurm_account 'mmid'.*they have: proj1") as e:
        check_slurm([job()])
    assert isinstance(e.value, ConfigError)


def test_a_missing_executor_plugin_names_the_package():
    with pytest.raises(ClusterUnfit, match="no-such-plugin is not installed.*==1.2"):
        require_executor_plugin(["no-such-plugin"], pins={"no-such-plugin": "1.2"})


def test_the_pinned_executor_plugins_are_installed():
    pins = lock_pins((ROOT / "requirements.lock").read_text())
    assert pins["snakemake-executor-plugin-slurm"] == "2.8.0"
    versions = require_executor_plugin(pins=pins)
    assert versions["snakemake-executor-plugin-slurm"] == "2.8.0"


def test_an_installed_plugin_off_its_pin_is_named():
    with pytest.raises(ClusterUnfit, match="requirements.lock pins 0.0.1"):
        require_executor_plugin(["snakemake-executor-plugin-slurm"],
                                pins={"snakemake-executor-plugin-slurm": "0.0.1"})


# --- the workflow's onstart ---------------------------------------------------------------------

SHEET = ("id\tsource\tenvironment\tlighting\tseed\tsplit\n"
         "a\tsynth:ros1\tcorridor\tbright\t1\ttrain\n"
         "b\tsynth:mcap\toffice\tbright\t2\ttest\n")


def run_slurm_workflow(tmp: Path, bin_dir: Path, *resources: str) -> subprocess.CompletedProcess:
    work = tmp / "wd"
    work.mkdir()
    (work / "config.yaml").write_text(f"sequences: sequences.tsv\n"
                                      f"calibration: {ROOT}/calibration/rig.yaml\n")
    (work / "sequences.tsv").write_text(SHEET)
    cmd = [str(BIN / "snakemake"), "--snakefile", str(ROOT / "Snakefile"), "--directory",
           str(work), "release", "--executor", "slurm", "--jobs", "4",
           "--default-resources", *resources]
    return subprocess.run(cmd, env=env_with(bin_dir), capture_output=True, text=True,
                          timeout=300)


def test_the_workflow_stops_before_submitting(tmp_path):
    r = run_slurm_workflow(tmp_path, fake_slurm(tmp_path, accounts="proj1\n"),
                           "slurm_partition=gpu", "slurm_account=mmid")
    out = r.stdout + r.stderr
    assert r.returncode != 0
    assert "nothing was submitted" in out, out[-3000:]
    lines = {line.split(" (rules ")[0].strip(): line for line in out.splitlines()
             if " (rules " in line}
    assert "is not a partition of this cluster (it has: cpu)" in lines["slurm_partition 'gpu'"]
    assert "is not an account of user" in lines["slurm_account 'mmid'"]
    assert "synth" in lines["slurm_partition 'gpu'"] and "baseline" in lines["slurm_account 'mmid'"]
    assert not (tmp_path / "submitted").exists()


def test_the_workflow_names_an_unreachable_controller(tmp_path):
    r = run_slurm_workflow(tmp_path, fake_slurm(tmp_path, sinfo=None),
                           "slurm_partition=cpu", "slurm_account=mmid")
    out = r.stdout + r.stderr
    assert r.returncode != 0 and "controller is unreachable" in out, out[-3000:]
    assert not (tmp_path / "submitted").exists()


def test_the_profile_asks_for_what_the_test_cluster_has():
    import yaml

    from mmid.cluster import testbed

    cfg = yaml.safe_load((ROOT / "profiles" / "slurm" / "config.yaml").read_text())
    assert cfg["executor"] == "slurm" and cfg["retries"] == 1
    assert cfg["default-resources"] == {"slurm_partition": testbed.PARTITION,
                                        "slurm_account": testbed.ACCOUNT}
    # a site's GPU partition for the baseline alone; every size comes from resources.yaml
    assert set(cfg["set-resources"]) == {"baseline"}
