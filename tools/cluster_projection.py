"""A release's wall time on 1, 4, 16 and 64 nodes of 32 cores, from one measured SLURM build.

    python tools/cluster_projection.py DIR [--group-overhead CPU_S]
        (DIR: what `make release-slurm` left)

Measured here: per rule the local build's CPU seconds and max RSS a job
(DIR/local/benchmarks/out), and from sacct (DIR/report.json) each SLURM job's overhead (its
elapsed time less its stage's, DIR/slurm/benchmarks/out) and the latency between a recording's
dependent jobs. Projected twice (mmid.cluster.projection): with the demo's recordings as they
are, and with the paper's recordings, whose stage CPU times are BENCHMARKS.md's projection of
the full release (PAPER_CPU_MIN) and the overheads those measured here. The baseline is left
out of both: the paper's is a GPU job.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from mmid.cluster import accounting
from mmid.cluster.projection import (
    CHAIN,
    GROUP,
    StageCost,
    costs_from,
    grouped_cost,
    recording_jobs,
    table,
)
from mmid.cluster.resources import measure

# BENCHMARKS.md, "Release build (issue 6)", command B at c2db3a6: CPU-min of each stage over
# the paper's 50 recordings (native resolutions and event rates, one calibration a recording)
PAPER_CPU_MIN = {"ingest": 7.2, "sync": 3.0, "calibrate": 10.4, "reproject": 14.4,
                 "render": 12.0, "export": 5.9}
PAPER_RECORDINGS = 50
PAPER_DEPTH_FRAMES = 15_980
DEMO_DEPTH_FRAMES_PER_RECORDING = 150  # 5 s at 30 Hz


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--group-overhead", type=float, default=None, metavar="CPU_S",
                    help="a group job's CPU-s beyond its stages, measured on a grouped build "
                         "(tests/cluster/test_cluster_short.py's report), to project a build "
                         "made a job a stage as grouped too")
    args = ap.parse_args(argv)
    report = json.loads((args.dir / "report.json").read_text())
    measured = measure(args.dir / "local" / "benchmarks" / "out")
    bench = {rule: {"jobs": m["jobs"], "cpu_s": m["sum_cpu_s"]} for rule, m in measured.items()
             if rule != "baseline"}
    recordings = bench["synth"]["jobs"]
    jobs = report["jobs"]
    for j in jobs:  # reports written before "start" was recorded
        if "start" not in j and j["submit"] is not None and j["queued_s"] is not None:
            j["start"] = j["submit"] + j["queued_s"]
    accounting.attach_stage_times(jobs, args.dir / "slurm" / "benchmarks" / "out")
    demo = costs_from(jobs, bench, recordings)
    grouped = GROUP in demo
    chain = recording_jobs(grouped)
    gaps = accounting.chain_gaps(jobs, chain)
    seen = accounting.chain_gaps(jobs, chain, to="submit")
    queued = [j["queued_s"] for j in jobs if j["queued_s"] is not None]
    idle = report.get("idle_submit_to_start_s") or []
    # on a cluster with CPUs to spare a dependency costs the executor's noticing the job done
    # and submitting the next (measured here), then SLURM's start on an idle node (measured)
    latency = statistics.median(seen) + statistics.median(idle or [0.0])
    print(f"measured: {recordings} demo recordings, {len(jobs)} SLURM jobs")
    print(f"submission to start: median {statistics.median(queued):.0f} s, max "
          f"{max(queued):.0f} s over the build's jobs; {idle} s for empty jobs on the idle "
          "cluster")
    print(f"end of a job to the submission of its recording's next: median "
          f"{statistics.median(seen):.1f} s (min {min(seen):.1f}, max {max(seen):.1f}); to its "
          f"start: median {statistics.median(gaps):.1f} s (max {max(gaps):.1f}), {len(gaps)} "
          f"steps; latency projected a dependency: {latency:.1f} s")
    print("\n| rule | jobs | CPU s a job | max RSS MB | overhead s a job (SLURM) |")
    print("|---|---|---|---|---|")
    for rule in (*CHAIN, "qa_figures", "release_data", "baseline"):
        if rule in measured:
            m = measured[rule]
            over = "(in the group job)" if grouped and rule in CHAIN else (
                f"{demo[rule].overhead_s:.1f}" if rule in demo else "(not projected)")
            print(f"| {rule} | {m['jobs']} | {m['sum_cpu_s'] / m['jobs']:.1f} | "
                  f"{m['max_rss_mb']:.0f} | {over} |")
    if grouped:
        print(f"| {GROUP} (group job) | {recordings} | {demo[GROUP].cpu_s:.1f} | - | "
              f"{demo[GROUP].overhead_s:.1f} |")
    variants = [("", demo)]
    if not grouped and args.group_overhead is not None:
        # measured a job a stage: the same figures with a recording's chain as the profile's
        # group job, whose overhead a grouped build measured
        variants.append((f", a recording's chain as one group job ({args.group_overhead:.1f} "
                         "CPU-s of overhead)", {**demo, GROUP: grouped_cost(
                             demo, args.group_overhead)}))
    for label, costs in variants:
        print(f"\nthe demo's recordings (5 s, reduced resolutions){label}, the baseline left "
              "out:\n")
        print(table(costs, latency))
    for label, costs in variants:
        print(f"\nthe paper's recordings (stage CPU from BENCHMARKS.md){label}, the baseline "
              "left out:\n")
        print(table(paper_costs(costs), latency))
    return 0


def paper_costs(demo: dict[str, StageCost]) -> dict[str, StageCost]:
    """The paper's recordings: BENCHMARKS.md's stage CPU times, the demo's per-job overheads."""
    paper = {r: c for r, c in demo.items() if r != "synth"}  # real recordings: no synth
    for rule, cpu_min in PAPER_CPU_MIN.items():
        paper[rule] = StageCost(cpu_s=cpu_min * 60 / PAPER_RECORDINGS,
                                overhead_s=demo[rule].overhead_s)
    if GROUP in paper:
        paper[GROUP] = grouped_cost(paper, paper[GROUP].overhead_s)
    frames = PAPER_DEPTH_FRAMES / PAPER_RECORDINGS / DEMO_DEPTH_FRAMES_PER_RECORDING
    paper["release_data"] = StageCost(cpu_s=demo["release_data"].cpu_s * frames,
                                      overhead_s=demo["release_data"].overhead_s)
    return paper


if __name__ == "__main__":
    sys.exit(main())
