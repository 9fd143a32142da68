"""A whole build measured as a maintainer runs it: wall time, every job's peak RSS, peak disk.

Runs ``snakemake --cores N TARGET`` in a checkout (``--dir``, its config.yaml and
sequences.tsv as they are), samples the disk its outputs take while it runs, then reads the
``benchmark:`` file of every job the build ran and prints, per rule, the jobs, their CPU and
wall seconds and their largest resident memory, the release's size and the disk peak. With
``--scale`` (the sheet's rows over the rows built) it also prints what the same build comes to
for the whole sheet, by the rows' share: a projection, labelled so.

    .venv/bin/python benchmarks/measure_build.py --dir ../seed5 --target release --scale 5

Disk is sampled with ``du`` (hard links counted once) over the build's own outputs (work/,
release/, logs/, .snakemake/, benchmarks/out/), the inputs (``data/``) apart; a peak between
two samples can be missed, so the period is short (``--every``), and each ``du`` costs a little
CPU beside the build. A job's peak RSS is Snakemake's benchmark figure, itself sampled (after
the job's first seconds, then periodically), so a short spike can be missed too; where the
job's log ends with the kernel's figures (``mmid.runtime``'s resources line: exact CPU and peak
RSS of the job's process, and the bytes it read and wrote through system calls), those are
used instead, and the table says which. The
projection scales what stays on disk by the rows and adds the build's transient peak (the
temp() aligned arrays of the jobs running at once) once.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

from mmid.cluster.resources import job_log_resources

OUTPUTS = ("work", "release", "logs", ".snakemake", "benchmarks/out")


def du_bytes(root: Path, rels: tuple[str, ...]) -> int:
    """Bytes on disk under ``root/rel`` for every rel that exists, hard links once."""
    paths = [str(root / r) for r in rels if (root / r).exists()]
    if not paths:
        return 0
    out = subprocess.run(["du", "-s", "-c", "-B1", *paths], capture_output=True, text=True,
                         check=False).stdout.strip().splitlines()
    return int(out[-1].split()[0]) if out else 0


class DiskSampler(threading.Thread):
    """The largest ``du_bytes`` seen, sampled every ``every`` seconds until stopped."""

    def __init__(self, root: Path, every: float) -> None:
        super().__init__(daemon=True)
        self.root, self.every = root, every
        self.peak, self.samples = 0, []
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            b = du_bytes(self.root, OUTPUTS)
            self.samples.append((time.time(), b))
            self.peak = max(self.peak, b)
            self.done.wait(self.every)

    def stop(self) -> None:
        self.done.set()
        self.join()
        b = du_bytes(self.root, OUTPUTS)
        self.samples.append((time.time(), b))
        self.peak = max(self.peak, b)


def _number(cell: str | None) -> float:
    """A benchmark file's figure; Snakemake writes NA (or -) for a job that ended before its
    first sample."""
    try:
        return float(cell)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return 0.0


def jobs_since(root: Path, start: float) -> list[dict]:
    """Every Snakemake benchmark file under benchmarks/out written after ``start``, with the
    kernel's CPU and peak RSS from the job's log where it has them (``source`` says which)."""
    rows = []
    for p in sorted((root / "benchmarks" / "out").rglob("*.tsv")):
        if p.stat().st_mtime < start:
            continue
        rel = p.relative_to(root / "benchmarks" / "out")
        kernel = job_log_resources(p, root / "benchmarks" / "out", root / "logs")
        with p.open() as f:
            for r in csv.DictReader(f, delimiter="\t"):
                row = {"rule": rel.parts[0], "job": p.stem, "s": float(r["s"]),
                       "cpu_s": _number(r.get("cpu_time")),
                       "max_rss_mb": _number(r.get("max_rss")), "source": "sampled"}
                if kernel is not None:
                    row.update(kernel, source="kernel")
                rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path, required=True, help="the checkout to build in")
    ap.add_argument("--target", default="release")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--every", type=float, default=5.0, help="disk sample period, s")
    ap.add_argument("--scale", type=float, default=None,
                    help="the sheet's rows over the rows built, for a projection")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    ap.add_argument("snakemake_args", nargs="*", help="passed on to snakemake (after --)")
    args = ap.parse_args()
    root = args.dir.resolve()
    snakemake = root / ".venv" / "bin" / "snakemake"
    cmd = [str(snakemake), "--cores", str(args.cores), *args.snakemake_args, args.target]
    start = time.time()
    sampler = DiskSampler(root, args.every)
    sampler.start()
    proc = subprocess.run(cmd, cwd=root, check=False)
    wall = time.time() - start
    sampler.stop()
    jobs = jobs_since(root, start)
    release = du_bytes(root, ("release",))
    inputs = du_bytes(root, ("data",))
    figures = {"command": " ".join(cmd), "returncode": proc.returncode, "wall_s": wall,
               "jobs": len(jobs),
               "peak_disk_bytes": sampler.peak, "end_disk_bytes": sampler.samples[-1][1],
               "release_bytes": release, "input_bytes": inputs, "rules": {}}
    print(f"\n{' '.join(cmd)} in {root}")
    if proc.returncode:
        # what finished is still measured; the exit status says the build did not
        print(f"THE BUILD FAILED (rc {proc.returncode}): the figures are of the jobs that "
              "finished")
    print(f"wall {wall / 60:.1f} min, {len(jobs)} jobs with a benchmark file")
    print("| rule | jobs | wall s (sum) | CPU s (sum) | longest job s | peak RSS of a job MB "
          "| read MB (MB/s of wall) | written MB (MB/s of wall) | figures |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for rule in sorted({j["rule"] for j in jobs}):
        js = [j for j in jobs if j["rule"] == rule]
        r = {"jobs": len(js), "wall_s": sum(j["s"] for j in js),
             "cpu_s": sum(j["cpu_s"] for j in js), "longest_s": max(j["s"] for j in js),
             "max_rss_mb": max(j["max_rss_mb"] for j in js),
             "max_rss_job": max(js, key=lambda j: j["max_rss_mb"])["job"],
             "source": "/".join(sorted({j["source"] for j in js})),
             "read_mb": sum(j.get("read_mb", 0.0) for j in js),
             "written_mb": sum(j.get("written_mb", 0.0) for j in js)}
        figures["rules"][rule] = r
        wall_s = max(r["wall_s"], 1e-9)
        io = (f"{r['read_mb']:.0f} ({r['read_mb'] / wall_s:.0f}) | "
              f"{r['written_mb']:.0f} ({r['written_mb'] / wall_s:.0f})"
              if "kernel" in r["source"] else "- | -")
        print(f"| {rule} | {r['jobs']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
              f"{r['longest_s']:.1f} | {r['max_rss_mb']:.0f} ({r['max_rss_job']}) | {io} "
              f"| {r['source']} |")
    top = max(jobs, key=lambda j: j["max_rss_mb"]) if jobs else None
    if top:
        print(f"largest job: {top['rule']} {top['job']}, {top['max_rss_mb']:.0f} MB resident")
    gb = 1e9
    print(f"disk of the build's outputs: peak {sampler.peak / gb:.1f} GB, at the end "
          f"{sampler.samples[-1][1] / gb:.1f} GB (release {release / gb:.1f} GB); the inputs "
          f"(data/) {inputs / gb:.1f} GB")
    if args.scale:
        s = args.scale
        end = sampler.samples[-1][1]
        # what stays scales with the rows; the transient part (temp() files) does not
        peak = end * s + max(sampler.peak - end, 0)
        print(f"projection to the whole sheet (x{s:g}, by the rows' share): wall "
              f"{wall * s / 60:.1f} min, release {release * s / gb:.0f} GB, the build's disk "
              f"at its peak {peak / gb:.0f} GB (what stays x{s:g}, plus this build's transient "
              f"{max(sampler.peak - end, 0) / gb:.1f} GB)")
        figures["projection"] = {"scale": s, "wall_s": wall * s, "release_bytes": release * s,
                                 "peak_disk_bytes": peak}
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1))
    if proc.returncode:
        sys.exit(f"the build failed (rc {proc.returncode}): {' '.join(cmd)}")


if __name__ == "__main__":
    main()
