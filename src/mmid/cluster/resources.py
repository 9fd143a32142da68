"""Each rule's request on a cluster, measured: ``workflow/resources.yaml``.

- ``load_resources(path)`` reads the table: per rule its ``threads`` (where not a config
  setting), ``mem_mb`` and ``runtime`` (minutes). ``retry_mem_mb(mem_mb, attempt)`` is what a
  retried job gets: a job SLURM killed for memory runs once more with twice as much.
- ``measure(bench_dir, logs_dir)`` reads a local build's ``benchmarks/out/<rule>/*.tsv``
  (Snakemake's benchmark files) and, where the job's log under ``logs_dir`` ends with the
  kernel's figures (``mmid.runtime``), takes its peak memory and CPU time from there: Snakemake
  samples every few seconds and can miss a short job's peak. ``derive(measured)`` turns each
  rule's largest figures into its request with the margins below; ``render_table`` writes the
  file, margins stated in its header.

The margins:

- ``mem_mb``  = MEM_FACTOR x the largest max_rss + JOB_OVERHEAD_MB, rounded up to 64 MB. The
  overhead is what a SLURM job holds besides the stage: the executor plugin runs Snakemake twice
  in it (the batch step's process, and the ``srun`` step's that starts the stage), each about
  150 MB resident with this workflow parsed (sacct's MaxRSS of the two steps on the test
  cluster, docs/cluster.md), and the job's cgroup counts both.
- ``runtime`` = RUNTIME_FACTOR x the longest wall time, whole minutes, at least
  RUNTIME_FLOOR_MIN (a 2-core shared machine's wall times move by 40% run to run, and a job over
  its --time is killed, not retried with more). That is the request of a job the size of the
  measured ones; a larger job asks for more: each job's log records its size (its inputs' MB,
  ``mmid.runtime.log_job_size``; synthesis the rays it casts), the table keeps the longest
  measured job's wall seconds per unit of size (``seconds_per_size``), and
  ``RuleResources.runtime_for(size)`` asks RUNTIME_FACTOR x that rate x the job's size, never
  less than ``runtime``. Snakemake evaluates a job's resources again once its inputs exist,
  right before it is submitted, so the size is the job's own.
- ``threads`` = the CPU time per wall second of the busiest job, rounded to a whole CPU (at
  least 1); left out for the rules in CONFIG_THREADS, whose threads are a config setting that
  decides their output bytes (the baseline's torch threads).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from mmid.errors import ClusterUnfit
from mmid.runtime import parse_job_size, parse_resources

RESOURCE_KEYS = ("threads", "mem_mb", "runtime")
RATE_KEY = "seconds_per_size"
MEM_FACTOR = 1.5
JOB_OVERHEAD_MB = 320
RUNTIME_FACTOR = 3.0
RUNTIME_FLOOR_MIN = 5
# benchmark directories named otherwise than their rule
RULE_OF_DIR = {"release": "release_data"}
CONFIG_THREADS = frozenset({"baseline"})


@dataclass(frozen=True)
class RuleResources:
    """One rule's request: CPUs, memory (MB) and wall time (minutes) of a first attempt.

    ``threads`` is None for a rule whose threads are a config setting (the baseline's).
    """

    mem_mb: int
    runtime: int
    threads: int | None = None
    seconds_per_size: float | None = None

    def runtime_for(self, size: float | None) -> int:
        """Minutes for a job of ``size`` (its rule's measure, ``mmid.runtime.log_job_size``):
        the measured rate scaled to it with the margin, never less than ``runtime``; the
        table's ``runtime`` where the size or the rate is unknown."""
        if not size or not self.seconds_per_size:
            return self.runtime
        minutes = RUNTIME_FACTOR * self.seconds_per_size * size / 60
        return max(self.runtime, math.ceil(round(minutes, 6)))  # not 201 for 200.00000000000003


def load_resources(path: str | Path) -> dict[str, RuleResources]:
    """The ``rules`` table of a resources file, every value a positive integer."""
    path = Path(path)
    return _checked_table(path, _rules_of(path))


def _rules_of(path: Path) -> dict:
    """The ``rules`` mapping of a resources file, as written."""
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ClusterUnfit(f"{path}: cannot read the resources table: {e}") from None
    rules = doc.get("rules") if isinstance(doc, dict) else None
    if not isinstance(rules, dict) or not rules:
        raise ClusterUnfit(f"{path}: no 'rules' table")
    return rules


def _checked_table(path: Path, rules: dict) -> dict[str, RuleResources]:
    table = {}
    for rule, entry in rules.items():
        if not isinstance(entry, dict):
            raise ClusterUnfit(f"{path}: rules.{rule} is not a mapping")
        values = {}
        for key in RESOURCE_KEYS:
            v = entry.get(key)
            if key == "threads" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ClusterUnfit(f"{path}: rules.{rule}.{key} must be a positive integer, "
                                   f"got {v!r}")
            values[key] = v
        rate = entry.get(RATE_KEY)
        if rate is not None:
            if isinstance(rate, bool) or not isinstance(rate, int | float) or not rate > 0:
                raise ClusterUnfit(f"{path}: rules.{rule}.{RATE_KEY} must be a positive "
                                   f"number, got {rate!r}")
            values[RATE_KEY] = float(rate)
        table[rule] = RuleResources(**values)
    return table


def retry_mem_mb(mem_mb: int, attempt: int) -> int:
    """Memory of attempt ``attempt`` (1, 2, ...): the first asks the table's, a retry twice it."""
    return mem_mb if attempt <= 1 else 2 * mem_mb


# --- from a local build's benchmarks ----------------------------------------------------------

def read_benchmark(path: Path) -> dict[str, float]:
    """Wall seconds ``s``, ``max_rss`` (MB) and ``cpu_time`` (s) of a Snakemake benchmark file."""
    with path.open() as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    if not rows:
        raise ClusterUnfit(f"{path}: no benchmark row")
    row = rows[-1]
    try:
        return {k: float(row[k]) for k in ("s", "max_rss", "cpu_time")}
    except (KeyError, TypeError, ValueError) as e:
        raise ClusterUnfit(f"{path}: not a Snakemake benchmark file ({e})") from None


def job_log_resources(bench_file: Path, bench_dir: Path, logs_dir: Path) -> dict | None:
    """The kernel's figures (``mmid.runtime.parse_resources``) in the log of the job whose
    benchmark file is ``bench_file`` (``job_log``); None where the log is missing or has no
    such line."""
    text = job_log(bench_file, bench_dir, logs_dir)
    return None if text is None else parse_resources(text)


def job_log(bench_file: Path, bench_dir: Path, logs_dir: Path) -> str | None:
    """The text of the log of the job whose benchmark file is ``bench_file``: every rule's log
    mirrors its benchmark file, ``<rule>/.../<job>.tsv`` under ``bench_dir`` and ``<rule>/.../
    <job>.log`` under ``logs_dir``. None where there is none."""
    log = (Path(logs_dir) / Path(bench_file).relative_to(bench_dir)).with_suffix(".log")
    return log.read_text(errors="replace") if log.is_file() else None


def read_job(path: Path, bench_dir: Path, logs_dir: Path | None) -> dict[str, float]:
    """``read_benchmark``, with ``max_rss`` and ``cpu_time`` the kernel's where the job's log
    under ``logs_dir`` gives them (``mmid.runtime.parse_resources``), and the job's ``size``
    where its log records one (``parse_job_size``)."""
    row = read_benchmark(path)
    text = None if logs_dir is None else job_log(path, bench_dir, logs_dir)
    kernel = None if text is None else parse_resources(text)
    if kernel is not None:
        row = {**row, "max_rss": kernel["max_rss_mb"], "cpu_time": kernel["cpu_s"]}
    size = None if text is None else parse_job_size(text)
    if size:
        row["size"] = size
    return row


def measure(bench_dir: Path, logs_dir: Path | None = None) -> dict[str, dict[str, float]]:
    """Per rule: jobs, the largest max_rss and wall time, the busiest CPU time per wall second,
    and the CPU time of all its jobs (the kernel's figures from the jobs' logs in
    ``logs_dir`` where they have them)."""
    out: dict[str, dict[str, float]] = {}
    bench_dir = Path(bench_dir)
    for d in sorted(p for p in bench_dir.iterdir() if p.is_dir()):
        rows = [read_job(p, bench_dir, logs_dir) for p in sorted(d.rglob("*.tsv"))]
        if not rows:
            continue
        out[RULE_OF_DIR.get(d.name, d.name)] = {
            "jobs": len(rows),
            "max_rss_mb": max(r["max_rss"] for r in rows),
            "max_wall_s": max(r["s"] for r in rows),
            "max_cpu_s": max(r["cpu_time"] for r in rows),
            "max_cpu_per_wall": max(r["cpu_time"] / max(r["s"], 1e-3) for r in rows),
            "sum_cpu_s": sum(r["cpu_time"] for r in rows),
        }
        # the rate of the longest job, whose fixed start-up is the smallest share of its wall
        longest = max(rows, key=lambda r: r["s"])
        if longest.get("size"):
            out[RULE_OF_DIR.get(d.name, d.name)]["size"] = longest["size"]
    return out


def kept_measurements(path: str | Path) -> dict[str, dict[str, float]]:
    """The ``measured`` figures of every rule of a resources table (what ``measure`` gave
    when it was made), to keep them while other rules are measured anew."""
    path = Path(path)
    rules = _rules_of(path)
    _checked_table(path, rules)  # the table is whole and sound
    out = {}
    for rule, entry in rules.items():
        m = entry.get("measured")
        if not isinstance(m, dict) or not {"jobs", "max_rss_mb", "max_wall_s"} <= set(m):
            raise ClusterUnfit(f"{path}: rules.{rule} has no measured figures to keep")
        out[rule] = {k: float(v) for k, v in m.items()}
    return out


def derive(m: dict[str, float], rule: str) -> dict[str, int | float]:
    """One rule's request from its measured figures, with the margins of this module."""
    mem = MEM_FACTOR * m["max_rss_mb"] + JOB_OVERHEAD_MB
    res = {"mem_mb": int(math.ceil(mem / 64) * 64),
           "runtime": max(RUNTIME_FLOOR_MIN, math.ceil(RUNTIME_FACTOR * m["max_wall_s"] / 60))}
    if rule not in CONFIG_THREADS:
        res = {"threads": max(1, round(m["max_cpu_per_wall"])), **res}
    if m.get("size"):
        res[RATE_KEY] = float(f"{m['max_wall_s'] / m['size']:.4g}")
    return res


def render_table(measured: dict[str, dict[str, float]], source: str) -> str:
    """The text of workflow/resources.yaml; ``source`` says which build was measured."""
    lines = [
        "# Each rule's request on a cluster: threads, mem_mb (MB) and runtime (minutes).",
        "# Generated by tools/resources_from_benchmarks.py (mmid.cluster.resources) from",
        f"# {source}; regenerate, do not edit.",
        f"# mem_mb  = {MEM_FACTOR:g} x the largest max_rss + {JOB_OVERHEAD_MB} MB (the job's "
        "two Snakemake processes), up to 64 MB",
        f"# runtime = {RUNTIME_FACTOR:g} x the longest wall time, whole minutes, at least "
        f"{RUNTIME_FLOOR_MIN}",
        f"# {RATE_KEY} = that job's wall seconds per unit of its size (inputs' MB; synth: "
        "millions of rays);",
        f"#   a larger job asks {RUNTIME_FACTOR:g} x the rate x its size, never less than "
        "runtime",
        "# threads = CPU time per wall second of the busiest job, rounded (baseline: from "
        "config.yaml)",
        "# A job killed for memory is retried once with twice its mem_mb (mmid.cluster).",
        "rules:",
    ]
    for rule, m in measured.items():
        # derived from the figures as written, so that the table reads as its own derivation
        written = {k: int(v) if k == "jobs" else round(v, 2) for k, v in m.items()
                   if k != "sum_cpu_s"}
        lines.append(f"  {rule}:")
        lines += [f"    {k}: {v}" for k, v in derive(written, rule).items()]
        lines.append("    measured: {" + ", ".join(f"{k}: {v}" for k, v in written.items()) + "}")
    return "\n".join(lines) + "\n"
