"""The SLURM check: every job the workflow is about to submit, compared with the cluster.

``check_slurm(jobs)`` runs before the first job is submitted (the workflow's ``onstart``) and
raises ``ClusterUnfit`` naming each job, its setting and what the cluster has: an unreachable
controller, a partition or account it lacks, a job with more CPUs, memory, time or GPUs than its
partition's nodes offer. ``fit_problems`` is its pure core; ``parse_sinfo`` reads ``sinfo``.
``require_executor_plugin()`` says which package to install when the SLURM executor plugin is
missing (Snakemake itself only lists the executors it has).
"""

from __future__ import annotations

import getpass
import importlib.metadata
import os
import re
import shutil
import subprocess
from collections.abc import Iterable
from dataclasses import dataclass

from mmid.errors import ClusterUnfit

# What `snakemake --executor slurm` needs: the executor, and the job-step executor that runs
# each job's rule on its node (both pinned in requirements.lock).
EXECUTOR_PLUGINS = ("snakemake-executor-plugin-slurm", "snakemake-executor-plugin-slurm-jobstep")

@dataclass(frozen=True)
class JobRequest:
    """What one job asks of the scheduler (partition/account None: the cluster's default)."""

    job: str
    partition: str | None
    account: str | None
    cpus: int
    mem_mb: int | None
    runtime: int | None
    gres: str | None = None


@dataclass(frozen=True)
class Partition:
    """A partition as sinfo reports it: the largest node's CPUs, memory and GRES names."""

    name: str
    default: bool
    up: bool
    cpus: int
    mem_mb: int
    max_minutes: int | None
    gres: frozenset[str]


def parse_time_limit(text: str) -> int | None:
    """sinfo's time limit (``infinite``, ``[d-]h:m:s``, ``m:s``, ``m``) in minutes; None: none."""
    text = text.strip()
    if text.lower() in ("infinite", "unlimited", "n/a", ""):
        return None
    days, _, rest = text.rpartition("-")
    parts = [int(p) for p in rest.split(":")]
    if len(parts) == 1:
        h, m, s = 0, parts[0], 0
    elif len(parts) == 2:
        h, (m, s) = 0, parts
    else:
        h, m, s = parts[-3:]
    return (int(days) if days else 0) * 1440 + h * 60 + m + (1 if s else 0)


def _gres_names(text: str) -> frozenset[str]:
    """GRES names of ``gpu:tesla:2(S:0),nic:1`` (``(null)``: none)."""
    names = set()
    for item in re.sub(r"\([^)]*\)", "", text).split(","):
        item = item.strip()
        if item and item != "(null)":
            names.add(item.split(":")[0])
    return frozenset(names)


SINFO_FORMAT = "%P|%a|%c|%m|%l|%G"


def parse_sinfo(text: str) -> dict[str, Partition]:
    """``sinfo -h -N -a -o SINFO_FORMAT`` (a line per node and partition) per partition."""
    parts: dict[str, Partition] = {}
    for line in text.splitlines():
        if not line.strip():
            continue
        name, avail, cpus, mem, limit, gres = line.split("|")
        default = name.endswith("*")
        name = name.rstrip("*")
        cpus_n = int(re.sub(r"\D.*", "", cpus) or 0)
        mem_n = int(re.sub(r"\D.*", "", mem) or 0)
        p = parts.get(name)
        parts[name] = Partition(
            name, default or (p is not None and p.default), avail.strip() == "up",
            max(cpus_n, p.cpus if p else 0), max(mem_n, p.mem_mb if p else 0),
            parse_time_limit(limit), _gres_names(gres) | (p.gres if p else frozenset()))
    return parts


def fit_problems(jobs: Iterable[JobRequest], partitions: dict[str, Partition],
                 accounts: set[str] | None) -> list[str]:
    """Every way a job does not fit the cluster (``accounts`` None: accounts not checked).

    A partition or account the cluster lacks is one problem naming every rule that asks for
    it; a job too large for its partition is a problem of its own.
    """
    problems: list[str] = []
    default = next((p for p in partitions.values() if p.default), None)
    have = ", ".join(sorted(partitions)) or "none"
    # (setting, value) -> the rules asking for it, in order of first appearance
    missing: dict[tuple[str, str], list[str]] = {}

    def lacks(setting: str, value: str, rule: str) -> None:
        rules = missing.setdefault((setting, value), [])
        if rule not in rules:
            rules.append(rule)

    def report(msg: str) -> None:
        if msg not in problems:
            problems.append(msg)

    for j in jobs:
        rule = j.job.split()[0]
        if accounts is not None and j.account is not None \
                and j.account.lower() not in accounts:
            lacks("slurm_account", j.account, rule)
        if j.partition is None:
            if default is None:
                lacks("slurm_partition", "", rule)
                continue
            part = default
        elif j.partition not in partitions:
            lacks("slurm_partition", j.partition, rule)
            continue
        else:
            part = partitions[j.partition]
        if not part.up:
            lacks("partition up", part.name, rule)
        if j.cpus > part.cpus:
            report(f"{j.job}: {j.cpus} CPUs, more than a node of partition {part.name!r} has "
                   f"({part.cpus})")
        if j.mem_mb is not None and j.mem_mb > part.mem_mb:
            report(f"{j.job}: mem_mb={j.mem_mb}, more than a node of partition {part.name!r} "
                   f"has ({part.mem_mb} MB)")
        if j.runtime is not None and part.max_minutes is not None \
                and j.runtime > part.max_minutes:
            report(f"{j.job}: runtime={j.runtime} min, over partition {part.name!r}'s time "
                   f"limit ({part.max_minutes} min)")
        for name in _gres_names(j.gres or ""):
            if name not in part.gres:
                report(f"{j.job}: gres {j.gres!r}, which no node of partition {part.name!r} "
                       f"has (it has: {', '.join(sorted(part.gres)) or 'no GRES'})")
    lead = []
    for (setting, value), rules in missing.items():
        by = f"(rule{'s' if len(rules) > 1 else ''} {', '.join(rules)})"
        if setting == "slurm_account":
            lead.append(f"slurm_account {value!r} {by} is not an account of user "
                        f"{getpass.getuser()!r} on this cluster (they have: "
                        f"{', '.join(sorted(accounts or ())) or 'none'})")
        elif setting == "partition up":
            lead.append(f"partition {value!r} {by} is not up")
        elif value:
            lead.append(f"slurm_partition {value!r} {by} is not a partition of this cluster "
                        f"(it has: {have})")
        else:
            lead.append(f"no slurm_partition {by} and the cluster has no default partition "
                        f"(it has: {have})")
    return lead + problems


def _slurm(cmd: list[str]) -> subprocess.CompletedProcess:
    if shutil.which(cmd[0]) is None:
        raise ClusterUnfit(f"{cmd[0]} not found: the SLURM client commands are not installed "
                           "on this machine, so jobs cannot be submitted from it")
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        raise ClusterUnfit(f"{' '.join(cmd)} did not answer in 60 s: the SLURM controller "
                           f"({_conf()}) is unreachable") from None


def _conf() -> str:
    return f"SLURM_CONF={os.environ.get('SLURM_CONF', '/etc/slurm/slurm.conf (default)')}"


def cluster_partitions() -> dict[str, Partition]:
    """The cluster's partitions, from ``sinfo`` (ClusterUnfit when the controller is away)."""
    r = _slurm(["sinfo", "-h", "-N", "-a", "-o", SINFO_FORMAT])
    if r.returncode != 0:
        raise ClusterUnfit(f"the SLURM controller is unreachable ({_conf()}): sinfo said: "
                           f"{r.stderr.strip() or r.stdout.strip()}")
    return parse_sinfo(r.stdout)


def user_accounts() -> set[str]:
    """The accounts the user may submit under, from ``sacctmgr`` (the accounting database)."""
    user = getpass.getuser()
    r = _slurm(["sacctmgr", "-n", "-P", "show", "associations", f"user={user}",
                "format=account"])
    if r.returncode != 0:
        raise ClusterUnfit(f"cannot list the SLURM accounts of user {user!r} ({_conf()}): "
                           f"sacctmgr said: {r.stderr.strip() or r.stdout.strip()}; a cluster "
                           "without accounting needs the executor setting no_account")
    return {line.strip().lower() for line in r.stdout.splitlines() if line.strip()}


def check_slurm(jobs: list[JobRequest], check_accounts: bool = True) -> None:
    """Raise ClusterUnfit listing every job that the cluster could not take as asked."""
    partitions = cluster_partitions()
    accounts = user_accounts() if check_accounts and any(j.account for j in jobs) else None
    problems = fit_problems(jobs, partitions, accounts)
    if problems:
        raise ClusterUnfit("the SLURM cluster cannot take this workflow's jobs as asked; "
                           "nothing was submitted:\n  " + "\n  ".join(problems))


def job_requests(jobs: Iterable) -> list[JobRequest]:
    """The requests of Snakemake jobs (``workflow.dag.needrun_jobs()``) run by the scheduler."""
    out = []
    for job in jobs:
        if job.is_local:
            continue
        res = job.resources
        wildcards = ", ".join(f"{k}={v}" for k, v in dict(job.wildcards).items())
        cpus = res.get("cpus_per_task") or job.threads
        out.append(JobRequest(
            job=f"{job.rule.name} ({wildcards})" if wildcards else job.rule.name,
            partition=_opt_str(res.get("slurm_partition")),
            account=_opt_str(res.get("slurm_account")),
            cpus=max(1, int(cpus)),
            mem_mb=res.get("mem_mb"),
            runtime=res.get("runtime"),
            gres=_opt_str(res.get("gres"))))
    return out


def _opt_str(v: object) -> str | None:
    return None if v is None or v == "" else str(v)


def require_executor_plugin(packages: Iterable[str] = EXECUTOR_PLUGINS,
                            pins: dict[str, str] | None = None) -> dict[str, str]:
    """The installed version of each package; ClusterUnfit naming those missing or off their pin.

    ``pins`` (package -> version, e.g. from requirements.lock) is checked where given.
    """
    versions, problems = {}, []
    for name in packages:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            want = f"=={pins[name]}" if pins and name in pins else ""
            problems.append(f"{name} is not installed (pip install '{name}{want}', or "
                            "`pip install -r requirements.lock`)")
            continue
        if pins and name in pins and versions[name] != pins[name]:
            problems.append(f"{name} {versions[name]} is installed, requirements.lock pins "
                            f"{pins[name]}")
    if problems:
        raise ClusterUnfit("the SLURM executor cannot run: " + "; ".join(problems))
    return versions


def lock_pins(text: str) -> dict[str, str]:
    """``name==version`` lines of a requirements lock, names lower-cased."""
    pins = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line and not line.startswith("-"):
            name, _, version = line.partition("==")
            pins[name.strip().lower()] = version.split(";")[0].strip()
    return pins
