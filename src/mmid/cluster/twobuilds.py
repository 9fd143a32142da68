"""The release built twice, locally and by a real SLURM cluster, and the two compared byte for byte.

``run(base, root)`` (``make release-slurm``; its short and fault forms in tests/cluster):

1. ``snakemake --cores 2 release`` in BASE/local (the README's local build),
2. a single-node cluster started in BASE/cluster (``mmid.cluster.testbed``),
3. ``snakemake --profile profiles/slurm release`` in BASE/slurm through the executor plugin, the
   baseline's partition set to the cluster's ``cpu`` (the test cluster has no GPU); with
   ``faults``, one running job cancelled with ``scancel`` and, later, the node set DOWN under
   another and resumed, then the same command run again, as a user would after a failure,
4. the two builds' ``SHA256SUMS`` (the release's and the baseline's) compared byte for byte,
   and what the scheduler recorded of every job (``mmid.cluster.accounting``),
5. the cluster stopped, whatever happened before.

Both working directories get one snapshot of the build's inputs, taken once at the start:
``config.yaml`` and ``sequences.tsv`` (the checkout's, or the texts given) and ``calibration/``;
the code both builds run is the checkout's, and a change to it while they run is a failure.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from mmid.cluster import accounting, testbed
from mmid.cluster.check import lock_pins, require_executor_plugin
from mmid.cluster.profile import profile_groups
from mmid.cluster.projection import job_chain

SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")
# The test cluster has no GPU: the baseline goes to the CPU partition (this replaces the
# profile's set-resources, whose only entry is the baseline's GPU partition and GRES).
CPU_BASELINE = ("--set-resources", "baseline:slurm_partition=cpu")
CHECKSUM_FILES = ("SHA256SUMS", "baseline/SHA256SUMS")


def prepare(workdir: Path, root: Path, config: str | None = None,
            sheet: str | None = None) -> None:
    """A working directory with the build's config, sequence sheet and rig."""
    workdir.mkdir(parents=True, exist_ok=True)
    for name, text in (("config.yaml", config), ("sequences.tsv", sheet)):
        if text is None:
            shutil.copy2(root / name, workdir / name)
        else:
            (workdir / name).write_text(text)
    shutil.copytree(root / "calibration", workdir / "calibration", dirs_exist_ok=True)


def snakemake(root: Path, workdir: Path, *args: str, env: dict[str, str] | None = None,
              log: Path, timeout: float = 7200) -> subprocess.CompletedProcess:
    """``snakemake --snakefile ROOT/Snakefile --directory WORKDIR ARGS``, its output in ``log``."""
    cmd = [SNAKEMAKE, "--snakefile", str(root / "Snakefile"), "--directory", str(workdir), *args]
    with log.open("a") as f:
        f.write(f"$ {' '.join(cmd)}\n")
        f.flush()
        r = subprocess.run(cmd, env=env, stdout=f, stderr=subprocess.STDOUT, text=True,
                           timeout=timeout)
        f.write(f"[exit {r.returncode}]\n")
    return r


def slurm_args(root: Path, set_resources: tuple[str, ...] = ()) -> list[str]:
    """The profile, the baseline on the CPU partition and any other ``RULE:RESOURCE=VALUE``
    (after the target: --set-resources takes every word up to the next option)."""
    return ["--profile", str(root / "profiles" / "slurm"), *CPU_BASELINE, *set_resources]


def release_dir(workdir: Path) -> Path | None:
    versions = sorted((workdir / "release").glob("*/SHA256SUMS"))
    return versions[0].parent if len(versions) == 1 else None


def checksum_files(workdir: Path) -> dict[str, bytes]:
    rel = release_dir(workdir)
    if rel is None:
        return {}
    return {name: (rel / name).read_bytes() for name in CHECKSUM_FILES if (rel / name).exists()}


def compare(local: Path, slurm: Path) -> list[str]:
    """Differences between the two builds' checksum files ([] when byte-identical)."""
    a, b = checksum_files(local), checksum_files(slurm)
    out = []
    for name in CHECKSUM_FILES:
        if name not in a or name not in b:
            where = [w for w, d in (("local", a), ("SLURM", b)) if name not in d]
            out.append(f"{name}: missing from the {' and the '.join(where)} build")
        elif a[name] != b[name]:
            diff = sorted(set(a[name].splitlines()) ^ set(b[name].splitlines()))
            out.append(f"{name}: {len(diff)} differing lines, e.g. "
                       + "; ".join(x.decode(errors="replace") for x in diff[:4]))
    return out


def tree_digest(root: Path) -> str:
    """The bytes of the code both builds run (Snakefile, workflow/, src/mmid, profiles/)."""
    h = hashlib.sha256()
    for top in ("Snakefile", "workflow", "src/mmid", "profiles"):
        p = root / top
        for f in sorted([p] if p.is_file() else p.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts:
                h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


# --- faults through the scheduler -------------------------------------------------------------

@dataclass
class Faults:
    """Injects the faults into a running SLURM build, one after the other, from a thread.

    First a job running for ``min_run_s`` is cancelled (``scancel``); then, under a job
    submitted after the cancel and running as long, the node is set DOWN (its jobs end
    NODE_FAIL) and, once that job is gone, set back (``resume``). ``done`` lists what was done,
    for the report.
    """

    cluster: testbed.Cluster
    min_run_s: float = 3.0
    timeout_s: float = 3600.0
    done: list[dict] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=120)
        # a build that ended before the node came back must not leave it down
        if self.cluster.node_state().rstrip("*~#").startswith(("down", "drain")):
            self.cluster.set_node("resume")

    def _running(self, after: int) -> tuple[str, str] | None:
        """A job submitted after job ``after``, running for min_run_s: its id and comment."""
        out = self.cluster.run("squeue", "-h", "-t", "RUNNING", "-o", "%i|%M|%k", check=False)
        for line in out.splitlines():
            jid, elapsed, comment = (line.split("|", 2) + ["", ""])[:3]
            if int(jid) > after and _seconds(elapsed) >= self.min_run_s:
                return jid, comment
        return None

    def _wait_job(self, after: int) -> tuple[str, str] | None:
        deadline = time.monotonic() + self.timeout_s
        while not self._stop.is_set() and time.monotonic() < deadline:
            job = self._running(after)
            if job is not None:
                return job
            time.sleep(0.5)
        return None

    def _last_id(self) -> int:
        out = self.cluster.run("squeue", "-h", "-t", "all", "-o", "%i", check=False)
        return max((int(j) for j in out.split()), default=0)

    def _run(self) -> None:
        job = self._wait_job(0)
        if job is None:
            return
        self.cluster.run("scancel", job[0])
        self.done.append({"fault": "scancel", "job": job[0], "rule": job[1], "t": time.time()})
        # the node goes down under a job submitted after the cancel (another stage, or the
        # cancelled job's retry), so that the two faults are seen apart
        job = self._wait_job(self._last_id())
        if job is None:
            return
        self.cluster.set_node("down")
        self.done.append({"fault": "node down", "job": job[0], "rule": job[1],
                          "t": time.time()})
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and job[0] in self.cluster.run(
                "squeue", "-h", "-t", "RUNNING", "-o", "%i", check=False).split():
            time.sleep(0.5)
        time.sleep(5)
        self.cluster.set_node("resume")
        self.cluster.wait_node(("idle", "mixed", "allocated"))
        self.done.append({"fault": "node resumed", "t": time.time()})


def _seconds(text: str) -> float:
    """squeue's elapsed time (``[d-][h:]m:s``) in seconds."""
    days, _, rest = text.rpartition("-")
    total = 0.0
    for part in rest.split(":"):
        total = total * 60 + float(part or 0)
    return total + (int(days) * 86400 if days else 0)


# --- the two builds ---------------------------------------------------------------------------

def run(base: Path, root: Path, config: str | None = None, sheet: str | None = None,
        faults: bool = False, set_resources: tuple[str, ...] = (),
        lifetime_s: int = 3 * 3600) -> tuple[dict, list[str]]:
    """Both builds in BASE (emptied first); the report and the differences ([]: identical).

    ``set_resources`` goes to the SLURM build alone (e.g. a memory too small for one rule).
    """
    root, base = Path(root).resolve(), Path(base).resolve()
    require_executor_plugin(pins=lock_pins((root / "requirements.lock").read_text()))
    if base.exists():
        shutil.rmtree(base)
    base.mkdir(parents=True)
    local, slurm, log = base / "local", base / "slurm", base / "build.log"
    digest = tree_digest(root)
    groups = profile_groups(root / "profiles" / "slurm")
    report: dict = {"commit": _describe(root), "faults": faults}
    prepare(local, root, config, sheet)
    prepare(slurm, root, config, sheet)

    t0 = time.monotonic()
    r = snakemake(root, local, "--cores", "2", "release", log=log)
    report["local_wall_s"] = round(time.monotonic() - t0, 1)
    if r.returncode != 0:
        return report, [f"the local build failed (exit {r.returncode}); see {log}"]

    failures = []
    cluster = testbed.start(base / "cluster", lifetime_s=lifetime_s)
    try:
        t0 = time.monotonic()
        args = slurm_args(root, set_resources)
        injector = Faults(cluster) if faults else None
        if injector is not None:
            injector.start()
        r = snakemake(root, slurm, "release", *args, env=cluster.env, log=log)
        report["slurm_runs"] = [{"exit": r.returncode,
                                 "wall_s": round(time.monotonic() - t0, 1)}]
        if injector is not None:
            injector.stop()
            report["faults_done"] = injector.done
            if len(injector.done) < 3:
                failures.append(f"only {len(injector.done)} of the 3 faults happened before "
                                "the SLURM build ended")
            # the user's answer to a failed build: the same command again
            t1 = time.monotonic()
            r = snakemake(root, slurm, "release", *args, env=cluster.env, log=log)
            report["slurm_runs"].append({"exit": r.returncode,
                                         "wall_s": round(time.monotonic() - t1, 1)})
        report["slurm_wall_s"] = round(time.monotonic() - t0, 1)
        report["idle_submit_to_start_s"] = accounting.probe_latency(cluster)
        jobs = accounting.job_records(cluster, groups)
    finally:
        cluster.stop()
    accounting.attach_stage_times(jobs, slurm / "benchmarks" / "out")
    report["scheduler"] = accounting.summary(jobs)
    report["chain_gaps_s"] = accounting.chain_gaps(jobs, job_chain(groups))
    report["jobs"] = jobs
    if r.returncode != 0:
        failures.append(f"the SLURM build failed (exit {r.returncode}); see {log}")
    else:
        diff = compare(local, slurm)
        report["files"] = len(checksum_files(local)["SHA256SUMS"].splitlines())
        report["identical"] = not diff
        failures += diff
    if tree_digest(root) != digest:
        failures.append(f"the code in {root} changed during the builds: they are not of one "
                        "tree")
    (base / "report.json").write_text(json.dumps(report, indent=1, default=str))
    return report, failures


def _describe(root: Path) -> str:
    try:
        r = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=root,
                           capture_output=True, text=True, timeout=10)
    except OSError:
        return ""
    return r.stdout.strip()
