"""A release's wall time on a cluster, projected from measured jobs (docs/cluster.md).

The model is plain and says what it leaves out. Per recording the workflow runs a chain of
one-CPU jobs (``CHAIN``, each stage after the one before; ``qa_figures`` beside ``publish``),
then the release-wide jobs one after the other (``RELEASE_WIDE``; their CPU time grows with the
recordings). Each job costs its stage's CPU time (the stages are single-threaded and CPU-bound)
plus the job's own overhead (the two Snakemake starts inside it: SLURM's CPU time of the job
less the stage's), and waits, before it starts, the latency between dependent jobs (the executor's
status checks seeing the job before it done, the submission, SLURM starting it).

With the profile's job group (``GROUP``: the chain's rules in one job a recording, one
overhead and one latency for all of them), ``costs`` holds the group as a rule of its own, and a
recording's chain is the group job, then ``qa_figures``.

On ``nodes`` x ``cores`` CPUs the recordings' jobs take the longer of two bounds: every job's
CPU-seconds over the CPUs, or one recording's chain, latencies included. The release-wide jobs
follow. Memory does not bind (no job asks for more than a node's memory per core). Left out:
the shared file system's bandwidth, and queueing behind other users' jobs.
"""

from __future__ import annotations

from dataclasses import dataclass

# one recording's jobs, each after the one before; qa_figures runs beside publish
CHAIN = ("synth", "ingest", "sync", "sync_session", "calibrate", "reproject", "render", "export",
         "publish")
BESIDE = ("qa_figures",)
RELEASE_WIDE = ("release_data", "baseline")
# the profile's group of a recording's chain (profiles/slurm/config.yaml, mmid.cluster.profile)
GROUP = "recording"


def recording_jobs(grouped: bool) -> tuple[str, ...]:
    """A recording's dependent jobs: a job a stage, or, grouped, the group's one job and then
    qa_figures (which runs after export, so after the group)."""
    return (GROUP, *BESIDE) if grouped else CHAIN


def job_chain(groups: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
    """A recording's dependent jobs under the profile's ``groups``."""
    return recording_jobs(set(groups.get(GROUP, ())) == set(CHAIN))


@dataclass(frozen=True)
class StageCost:
    """One rule's job: stage CPU seconds, the job's overhead seconds, its CPUs.

    For a release-wide rule ``cpu_s`` is its CPU seconds per recording of the release.
    """

    cpu_s: float
    overhead_s: float
    cpus: int = 1


@dataclass(frozen=True)
class Projection:
    recordings: int
    nodes: int
    cores: int
    wall_s: float
    bound: str          # what bounds the wall time
    work_s: float       # the recordings' jobs under the work bound
    chain_s: float      # one recording's chain under the chain bound
    release_wide_s: float


def project(costs: dict[str, StageCost], recordings: int, nodes: int, cores: int,
            latency_s: float) -> Projection:
    """The wall time of ``recordings`` on ``nodes`` x ``cores`` CPUs (grouped where ``costs``
    has the ``GROUP``)."""
    chain = recording_jobs(GROUP in costs)
    per_rec = dict.fromkeys(r for r in (*chain, *BESIDE) if r in costs)
    cpu_seconds = {r: recordings * (costs[r].cpu_s + costs[r].overhead_s) * costs[r].cpus
                   for r in per_rec}
    work_s = sum(cpu_seconds.values()) / (nodes * cores)
    chain_s = sum(costs[r].cpu_s + costs[r].overhead_s + latency_s
                  for r in chain if r in costs)
    release_wide_s = sum(costs[r].cpu_s * recordings + costs[r].overhead_s + latency_s
                         for r in RELEASE_WIDE if r in costs)
    if work_s >= chain_s:
        heaviest = max(cpu_seconds, key=cpu_seconds.get)
        share = cpu_seconds[heaviest] / sum(cpu_seconds.values())
        bound = f"CPUs (largest: {heaviest}, {share:.0%})"
    else:
        bound = "one recording's chain of jobs"
    if release_wide_s > max(work_s, chain_s):
        bound = f"{' + '.join(r for r in RELEASE_WIDE if r in costs)}, then {bound}"
    wall = max(work_s, chain_s) + release_wide_s
    return Projection(recordings, nodes, cores, wall, bound, work_s, chain_s, release_wide_s)


def minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def table(costs: dict[str, StageCost], latency_s: float,
          recordings: tuple[int, ...] = (50, 500), nodes: tuple[int, ...] = (1, 4, 16, 64),
          cores: int = 32) -> str:
    """The projections as a Markdown table."""
    lines = ["| recordings | nodes x cores | wall time | recordings' jobs: CPUs / chain | "
             "release-wide | bound by |", "|---|---|---|---|---|---|"]
    for n in recordings:
        for k in nodes:
            p = project(costs, n, k, cores, latency_s)
            lines.append(f"| {n} | {k} x {cores} | {minutes(p.wall_s)} | "
                         f"{minutes(p.work_s)} / {minutes(p.chain_s)} | "
                         f"{minutes(p.release_wide_s)} | {p.bound} |")
    return "\n".join(lines)


def costs_from(jobs: list[dict], bench: dict[str, dict[str, float]],
               recordings: int) -> dict[str, StageCost]:
    """Per rule: the local build's mean CPU seconds a job (``bench``: rule -> jobs, cpu_s, the
    total) or, release-wide, a recording; and the mean overhead a job of the SLURM build's
    completed jobs in CPU seconds (sacct's TotalCPU of the job less its stage's), which a
    loaded machine does not stretch as it does wall time."""
    out = {}
    for rule, b in bench.items():
        done = [j for j in jobs if j["rule"] == rule and j["state"] == "COMPLETED"
                and j.get("stage_cpu_s") is not None]
        overhead = sum(j["cpu_s"] - j["stage_cpu_s"] for j in done) / len(done) if done else 0.0
        per = recordings if rule in RELEASE_WIDE else b["jobs"]
        out[rule] = StageCost(cpu_s=b["cpu_s"] / per, overhead_s=max(0.0, overhead))
    # A group job's comment names no recording, so its overhead is the mean over the group
    # jobs: their CPU time less a recording's stages as the local build measured them.
    groups = [j for j in jobs if j["rule"] == GROUP and j["state"] == "COMPLETED"]
    if groups and all(r in out for r in CHAIN):
        stages = sum(out[r].cpu_s for r in CHAIN)
        out[GROUP] = grouped_cost(out, sum(j["cpu_s"] for j in groups) / len(groups) - stages)
    return out


def grouped_cost(costs: dict[str, StageCost], overhead_s: float) -> StageCost:
    """The group job of a recording's chain: its stages' CPU time (those in ``costs``: a real
    recording has no synth) and one job's overhead."""
    return StageCost(cpu_s=sum(costs[r].cpu_s for r in CHAIN if r in costs),
                     overhead_s=max(0.0, overhead_s))
