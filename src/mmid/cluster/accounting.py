"""What the test cluster's accounting (sacct) recorded of each job: rule, state, times, memory.

``job_records(cluster)`` reads every job and folds its steps in (the batch step and the srun
step run at once, so their peaks add up); a group job (the profile's ``groups``) is named for
its group and lists its rules. ``summary`` gives per rule (or group) the largest elapsed time,
CPU time and memory against the memory asked, and the time from submission to start.
"""

from __future__ import annotations

import statistics
from datetime import datetime
from pathlib import Path

from mmid.cluster.resources import read_benchmark
from mmid.cluster.testbed import Cluster

SACCT_FIELDS = ("JobIDRaw", "JobName", "Comment", "State", "Submit", "Start", "End",
                "ElapsedRaw", "TotalCPU", "ReqMem", "MaxRSS", "Timelimit", "AllocCPUS")


def _ts(text: str) -> float | None:
    try:
        return datetime.fromisoformat(text).timestamp()
    except ValueError:
        return None


def _mb(text: str) -> float:
    """sacct's sizes (``123K``, ``1.5G``, ``100M``) in MB."""
    text = text.strip()
    if not text:
        return 0.0
    scale = {"K": 1 / 1024, "M": 1.0, "G": 1024.0, "T": 1024.0 ** 2}
    if text[-1] in scale:
        return float(text[:-1]) * scale[text[-1]]
    return float(text) / 2 ** 20


def _cpu_s(text: str) -> float:
    """sacct's TotalCPU (``[d-][hh:]mm:ss[.fff]``) in seconds."""
    days, _, rest = text.partition("-") if "-" in text else ("0", "", text)
    parts = [float(p) for p in rest.split(":")]
    while len(parts) < 3:
        parts.insert(0, 0.0)
    return int(days) * 86400 + parts[0] * 3600 + parts[1] * 60 + parts[2]


def job_rules(comment: str, groups: dict[str, tuple[str, ...]]) -> tuple[str, tuple[str, ...]]:
    """The rule (or group) a job's comment names and the rules the job ran.

    The executor plugin writes ``rule_R_wildcards_W``; for a group job R is the group's name
    and its first five rules (``G_r1_r2_..._r5_...``), so the rules come from the profile.
    """
    name = comment.removeprefix("rule_").partition("_wildcards_")[0]
    for group, rules in groups.items():
        if name.startswith(f"{group}_"):
            return group, rules
    return name, (name,)


def job_records(cluster: Cluster, groups: dict[str, tuple[str, ...]]) -> list[dict]:
    """Every job the cluster ran: its rule (a group job: the group, and its ``rules``), state,
    times and memory (steps folded in). ``groups``: the profile's (``profile_groups``)."""
    out = cluster.run("sacct", "-a", "-P", "-n", "--starttime", "2000-01-01",
                      "--format=" + ",".join(SACCT_FIELDS))
    jobs: dict[str, dict] = {}
    for line in out.splitlines():
        row = dict(zip(SACCT_FIELDS, line.split("|"), strict=False))
        jid, _, step = row["JobIDRaw"].partition(".")
        if not step:
            submit, start, end = _ts(row["Submit"]), _ts(row["Start"]), _ts(row["End"])
            rule, rules = job_rules(row["Comment"], groups)
            jobs[jid] = {
                "id": int(jid), "rule": rule, "rules": list(rules), "comment": row["Comment"],
                "state": row["State"],
                "queued_s": (start - submit) if submit and start else None,
                "elapsed_s": int(row["ElapsedRaw"] or 0), "cpu_s": _cpu_s(row["TotalCPU"]),
                "req_mem_mb": _mb(row["ReqMem"]), "max_rss_mb": 0.0, "steps": {},
                "submit": submit, "start": start, "end": end}
        elif jid in jobs:
            rss = _mb(row["MaxRSS"])
            jobs[jid]["steps"][step] = {"state": row["State"], "max_rss_mb": rss}
            # the job's steps run at once (batch and srun): their peaks add up
            jobs[jid]["max_rss_mb"] += rss
    return sorted(jobs.values(), key=lambda j: j["id"])


def summary(jobs: list[dict]) -> dict:
    """Per rule its largest figures; over all jobs their states and submission-to-start times."""
    queued = [j["queued_s"] for j in jobs if j["queued_s"] is not None]
    by_rule: dict[str, dict] = {}
    for j in jobs:
        r = by_rule.setdefault(j["rule"], {"jobs": 0, "max_elapsed_s": 0, "max_cpu_s": 0.0,
                                           "max_rss_mb": 0.0, "req_mem_mb": 0.0})
        r["jobs"] += 1
        r["max_elapsed_s"] = max(r["max_elapsed_s"], j["elapsed_s"])
        r["max_cpu_s"] = max(r["max_cpu_s"], j["cpu_s"])
        r["max_rss_mb"] = max(r["max_rss_mb"], j["max_rss_mb"])
        r["req_mem_mb"] = max(r["req_mem_mb"], j["req_mem_mb"])
    return {
        "jobs": len(jobs),
        # the rules the build's jobs ran (the latency probe's empty jobs have none)
        "rules": sorted({r for j in jobs for r in j.get("rules") or [j["rule"]] if r}),
        "states": {s: sum(j["state"] == s for j in jobs) for s in {j["state"] for j in jobs}},
        "queued_s_median": statistics.median(queued) if queued else None,
        "queued_s_max": max(queued) if queued else None,
        "by_rule": by_rule,
    }


def format_summary(s: dict) -> str:
    """The summary as a table, a line per rule."""
    lines = [f"scheduler: {s['jobs']} jobs {s['states']}; submission to start median "
             f"{s['queued_s_median']} s, max {s['queued_s_max']} s",
             "  rule            jobs  max elapsed s  max CPU s  max RSS MB (all steps)  "
             "mem asked MB"]
    for rule, r in sorted(s["by_rule"].items()):
        lines.append(f"  {rule:<15} {r['jobs']:>4}  {r['max_elapsed_s']:>13}  "
                     f"{r['max_cpu_s']:>9.1f}  {r['max_rss_mb']:>22.0f}  "
                     f"{r['req_mem_mb']:>12.0f}")
    return "\n".join(lines)


# benchmark directories named otherwise than their rule
BENCH_DIR_OF_RULE = {"release_data": "release"}


def attach_stage_times(jobs: list[dict], bench_dir: Path) -> None:
    """Each completed job's ``stage_s`` and ``stage_cpu_s``: its rule's wall and CPU time in the
    build's benchmark file.

    A job's comment (``rule_R_wildcards_W``, the executor plugin's) names its file,
    ``<bench_dir>/<R>/**/<W>.tsv``; a rule without wildcards has one file. The job's own
    overhead is then its elapsed time (CPU time) less the stage's. A group job's comment names
    no wildcards (the plugin's), so its recording, and its stages' times, are not known here.
    """
    for j in jobs:
        if j["state"] != "COMPLETED":
            continue
        rule, _, wildcards = j["comment"].removeprefix("rule_").partition("_wildcards_")
        d = Path(bench_dir) / BENCH_DIR_OF_RULE.get(rule, rule)
        files = sorted(d.rglob(f"{wildcards}.tsv" if wildcards else "*.tsv")) \
            if d.is_dir() else []
        if len(files) == 1:
            b = read_benchmark(files[0])
            j["stage_s"], j["stage_cpu_s"] = b["s"], b["cpu_time"]


def chain_gaps(jobs: list[dict], chain: tuple[str, ...], to: str = "start") -> list[float]:
    """Seconds from the end of a recording's job to the start (``to="submit"``: the
    submission) of its next stage's job.

    What a dependency costs on the cluster: the executor seeing the job done (its status
    checks), submitting the next, and SLURM starting it (which, on a cluster short of CPUs,
    includes waiting for one). A group job names no recording: the job after it follows the
    last group job that ended before its submission.
    """
    done: dict[tuple[str, str], dict] = {}
    unnamed: dict[str, list[dict]] = {}
    for j in jobs:
        if j["state"] == "COMPLETED":
            wildcards = j["comment"].partition("_wildcards_")[2]
            done[(j["rule"], wildcards)] = j
            if not wildcards and j["end"]:
                unnamed.setdefault(j["rule"], []).append(j)
    gaps = []
    for (rule, rec), j in done.items():
        if rule in chain and chain.index(rule) > 0 and rec:
            before = chain[chain.index(rule) - 1]
            prev = done.get((before, rec))
            if prev is None and j["submit"]:
                ended = [p for p in unnamed.get(before, []) if p["end"] <= j["submit"]]
                prev = max(ended, key=lambda p: p["end"]) if ended else None
            if prev is not None and prev["end"] and j[to]:
                gaps.append(j[to] - prev["end"])
    return gaps


def probe_latency(cluster: Cluster, n: int = 5) -> list[float]:
    """Submission to start of ``n`` empty jobs on the idle cluster, one after the other (sacct's
    times are whole seconds)."""
    ids = []
    for _ in range(n):
        ids.append(cluster.run("sbatch", "--parsable", "--wait", "-p", cluster.partition,
                               "-A", cluster.account, "--mem=50", "-o", "/dev/null",
                               "--wrap", "true", timeout=120).strip().split(";")[0])
    out = cluster.run("sacct", "-X", "-P", "-n", "-j", ",".join(ids), "--format=Submit,Start")
    times = []
    for line in out.splitlines():
        submit, start = (_ts(t) for t in line.split("|"))
        if submit is not None and start is not None:
            times.append(start - submit)
    return times
