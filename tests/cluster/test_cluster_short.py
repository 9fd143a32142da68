"""The release through a real single-node SLURM cluster, in the form `make test` (and CI) runs:
two short recordings built locally and through `snakemake --profile profiles/slurm`, compared
byte for byte; no faults (`make test-slurm` adds them: tests/cluster/test_cluster_release.py).

With the profile's job groups a recording's chain of stages is one SLURM job, so the build
waits for the scheduler five times instead of about twelve: about two minutes on an idle 2-core
machine, on top of the one-minute local build. Runs where the cluster can (root; the Debian
packages are installed when missing), skipped elsewhere.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers.tiny_release import tiny_config, tiny_sheet

from mmid.cluster import testbed, twobuilds
from mmid.cluster.projection import CHAIN, GROUP, RELEASE_WIDE

ROOT = Path(__file__).resolve().parents[2]
UNAVAILABLE = testbed.unavailable()  # why the cluster cannot run here (None: it can)

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(UNAVAILABLE is not None,
                                 reason=f"no test cluster here: {UNAVAILABLE}")]


@pytest.fixture(scope="module")
def builds(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, list[str], Path]:
    base = tmp_path_factory.mktemp("release_slurm_short")
    report, failures = twobuilds.run(base, ROOT, tiny_config(), tiny_sheet(rows=2),
                                     lifetime_s=1200)
    return report, failures, base


def test_the_slurm_build_equals_the_local_build_byte_for_byte(builds):
    report, failures, _ = builds
    assert failures == []
    assert report["identical"] and report["files"] > 10
    assert [r["exit"] for r in report["slurm_runs"]] == [0]


def test_every_rule_ran_through_the_scheduler_a_recordings_chain_as_one_job(builds):
    report, _, _ = builds
    assert {*CHAIN, "qa_figures", *RELEASE_WIDE} <= set(report["scheduler"]["rules"])
    jobs = report["jobs"]
    assert all(j["state"] == "COMPLETED" for j in jobs)
    groups = [j for j in jobs if j["rule"] == GROUP]
    assert len(groups) == 2 and all(j["rules"] == list(CHAIN) for j in groups)
    assert not any(j["rule"] in CHAIN for j in jobs)
    assert len(report["chain_gaps_s"]) == 2  # a group job to its recording's qa_figures


def test_no_daemon_is_left_running(builds):
    _, _, base = builds
    assert testbed.marked_pids(base / "cluster") == []
    assert not (base / "cluster" / "cluster.json").exists()
