"""What the scheduler recorded, read back; and the projection's two bounds."""

from __future__ import annotations

from pathlib import Path

import pytest

from mmid.cluster.accounting import _cpu_s, _mb, chain_gaps, job_rules, summary
from mmid.cluster.profile import profile_groups
from mmid.cluster.projection import (
    CHAIN,
    GROUP,
    StageCost,
    costs_from,
    grouped_cost,
    job_chain,
    project,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("text", "mb"), [("2048K", 2.0), ("1.5G", 1536.0), ("100M", 100.0),
                                          ("", 0.0)])
def test_sacct_sizes(text, mb):
    assert _mb(text) == mb


@pytest.mark.parametrize(("text", "s"), [("00:01.500", 1.5), ("01:02:03", 3723.0),
                                         ("1-00:00:01", 86401.0)])
def test_sacct_cpu_times(text, s):
    assert _cpu_s(text) == s


def rec_job(rule: str, rec: str, start: float, end: float, state: str = "COMPLETED") -> dict:
    return {"id": int(start), "rule": rule, "comment": f"rule_{rule}_wildcards_{rec}",
            "state": state, "submit": start - 1, "start": start, "end": end,
            "queued_s": 1.0, "elapsed_s": int(end - start), "cpu_s": end - start,
            "req_mem_mb": 100.0, "max_rss_mb": 50.0}


def test_the_gap_between_dependent_jobs_of_a_recording():
    jobs = [rec_job("synth", "a", 0, 10), rec_job("ingest", "a", 13, 20),
            rec_job("ingest", "b", 5, 9), rec_job("sync", "a", 20, 30, state="FAILED")]
    assert chain_gaps(jobs, CHAIN) == [3.0]
    s = summary(jobs)
    assert s["jobs"] == 4 and s["states"] == {"COMPLETED": 3, "FAILED": 1}
    assert s["by_rule"]["ingest"]["jobs"] == 2


COSTS = {rule: StageCost(cpu_s=10.0, overhead_s=2.0) for rule in CHAIN}
COSTS["render"] = StageCost(cpu_s=100.0, overhead_s=2.0)
COSTS["release_data"] = StageCost(cpu_s=0.5, overhead_s=2.0)  # a recording's share


def test_few_cpus_are_bound_by_the_cpus_and_the_largest_stage():
    p = project(COSTS, recordings=500, nodes=1, cores=32, latency_s=5)
    work = 500 * ((len(CHAIN) - 1) * 12 + 102) / 32
    assert p.work_s == pytest.approx(work) and p.wall_s > work
    assert p.bound.startswith("CPUs (largest: render")


def test_many_cpus_are_bound_by_one_recordings_chain():
    p = project(COSTS, recordings=50, nodes=64, cores=32, latency_s=5)
    assert p.chain_s == pytest.approx((len(CHAIN) - 1) * 17 + 107)
    assert p.release_wide_s == pytest.approx(0.5 * 50 + 2 + 5)
    assert p.bound == "one recording's chain of jobs"
    assert p.wall_s == pytest.approx(p.chain_s + p.release_wide_s)


def test_the_profile_groups_a_recordings_chain_into_one_job():
    groups = profile_groups(ROOT / "profiles" / "slurm")
    assert groups == {GROUP: CHAIN}
    assert job_chain(groups) == (GROUP, "qa_figures") and job_chain({}) == CHAIN


def test_a_group_jobs_comment_names_its_group_and_its_overhead_comes_from_the_totals():
    groups = {GROUP: CHAIN}
    # the plugin's comment: the group and its first five rules sorted (no wildcards)
    comment = "rule_recording_calibrate_export_ingest_publish_render_..."
    assert job_rules(comment, groups) == (GROUP, CHAIN)
    assert job_rules("rule_qa_figures_wildcards_t_a", groups) == ("qa_figures", ("qa_figures",))
    jobs = [{**rec_job(GROUP, "", 0, 50), "comment": comment, "rules": list(CHAIN),
             "cpu_s": cpu + 10.0 * len(CHAIN)} for cpu in (0.0, 4.0)]
    jobs.append({**rec_job("", "", 60, 61), "comment": ""})  # the latency probe's empty job
    bench = {r: {"jobs": 2, "cpu_s": 2 * 10.0} for r in CHAIN}
    costs = costs_from(jobs, bench, recordings=2)
    stages = 10.0 * len(CHAIN)
    assert costs[GROUP].cpu_s == pytest.approx(stages)
    assert costs[GROUP].overhead_s == pytest.approx(2.0)  # the mean group job less its stages
    assert summary(jobs)["rules"] == sorted(CHAIN)
    # qa_figures follows the group job that ended last before it was submitted
    qa = [rec_job("qa_figures", "t_a", 55, 60), rec_job("qa_figures", "t_b", 70, 75)]
    jobs[1]["end"] = 66.0
    assert chain_gaps(jobs + qa, job_chain(groups)) == [5.0, 4.0]


def test_a_grouped_chain_pays_one_overhead_and_one_latency():
    costs = {**COSTS, "qa_figures": StageCost(cpu_s=1.0, overhead_s=2.0)}
    costs[GROUP] = grouped_cost(costs, overhead_s=3.0)
    p = project(costs, recordings=50, nodes=64, cores=32, latency_s=5)
    assert p.chain_s == pytest.approx(((len(CHAIN) - 1) * 10 + 100 + 3 + 5) + (1 + 2 + 5))
    ungrouped = project(COSTS, recordings=50, nodes=64, cores=32, latency_s=5)
    assert p.chain_s < ungrouped.chain_s
