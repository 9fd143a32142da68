"""The release built by a real single-node SLURM cluster, byte-identical to the local build.

The reduced form of `make release-slurm` (two short recordings): one local build, one build
through `snakemake --profile profiles/slurm` on a cluster started from Debian's packages, with
the faults the scheduler brings: a job cancelled with scancel, the node set DOWN under a running
job and resumed, then the same command again; and one rule given too little memory, killed by
SLURM and retried once with more. Runs where the cluster can (root; the packages are installed
when missing), skipped elsewhere. It builds through the cluster twice (under the faults, then the
rerun), so `make test` leaves it to `make test-slurm` and runs the short form without faults
(tests/cluster/test_cluster_short.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers.tiny_release import tiny_config, tiny_sheet

from mmid.cluster import testbed, twobuilds

ROOT = Path(__file__).resolve().parents[2]
UNAVAILABLE = testbed.unavailable()  # why the cluster cannot run here (None: it can)

pytestmark = [pytest.mark.slow, pytest.mark.cluster,
              pytest.mark.skipif(UNAVAILABLE is not None,
                                 reason=f"no test cluster here: {UNAVAILABLE}")]

TINY_CONFIG = tiny_config()
TINY_SHEET = tiny_sheet(rows=2)

# qa_figures' first attempt gets less memory than its job's two Snakemake processes hold: SLURM
# kills it (OUT_OF_MEMORY) and the retry asks for more (the workflow's own rule: mem_mb()).
SQUEEZED_MB, RETRY_MB = 120, 1024
SQUEEZE = (f"qa_figures:mem_mb={SQUEEZED_MB} if attempt == 1 else {RETRY_MB}",)


@pytest.fixture(scope="module")
def builds(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, list[str], Path]:
    base = tmp_path_factory.mktemp("release_slurm")
    report, failures = twobuilds.run(base, ROOT, TINY_CONFIG, TINY_SHEET, faults=True,
                                     set_resources=SQUEEZE, lifetime_s=1800)
    return report, failures, base


def test_the_slurm_build_is_byte_identical_to_the_local_build(builds):
    report, failures, _ = builds
    assert failures == []
    assert report["identical"] and report["files"] > 10


def test_every_rule_ran_as_a_slurm_job(builds):
    report, _, base = builds
    rules = set(report["scheduler"]["rules"])
    assert {"synth", "ingest", "sync", "calibrate", "reproject", "render", "export",
            "publish", "qa_figures", "release_data", "baseline"} <= rules
    assert all(j["state"] for j in report["jobs"])


def test_a_cancelled_job_and_a_downed_node_are_survived(builds):
    report, _, base = builds
    faults = [f["fault"] for f in report["faults_done"]]
    assert faults == ["scancel", "node down", "node resumed"]
    states = {j["id"]: j["state"] for j in report["jobs"]}
    cancelled, downed = (int(f["job"]) for f in report["faults_done"][:2])
    assert states[cancelled].startswith("CANCELLED")
    assert states[downed] == "NODE_FAIL"
    # the run under the faults failed or finished; the rerun finished
    assert report["slurm_runs"][-1]["exit"] == 0


def test_a_job_killed_for_memory_is_retried_once_with_more(builds):
    report, _, base = builds
    qa = [j for j in report["jobs"] if j["rule"] == "qa_figures"]
    killed = [j for j in qa if j["state"] == "OUT_OF_MEMORY"]
    assert killed and all(round(j["req_mem_mb"]) == SQUEEZED_MB for j in killed)
    done = [j for j in qa if j["state"] == "COMPLETED"]
    assert len(done) == 2 and all(round(j["req_mem_mb"]) == RETRY_MB for j in done)
    log = (base / "build.log").read_text()
    assert "SLURM status is: 'OUT_OF_MEMORY'" in log and "Trying to restart job" in log


def test_no_daemon_is_left_running(builds):
    _, _, base = builds
    assert testbed.marked_pids(base / "cluster") == []
    assert not (base / "cluster" / "cluster.json").exists()
