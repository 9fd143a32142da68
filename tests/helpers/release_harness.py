"""The workflow harness the release tests build through: a scratch copy of the workflow on tiny recordings."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


TESTS = Path(__file__).resolve().parents[1]


SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")


pytestmark = pytest.mark.slow


HARNESS = """
configfile: "config.yaml"

include: "@ROOT@/workflow/rules/common.smk"
include: "@ROOT@/workflow/rules/export.smk"
include: "@ROOT@/workflow/rules/release.smk"


rule data:
    input:
        rules.release_data.output,
    default_target: True


rule upstream:
    # Stand-in for ingest..render: the contract's intermediates and QA figures.
    input:
        ancient(bag_input),
    output:
        ingest=directory(f"{WORK}/{{rec}}/ingest"),
        sync=f"{WORK}/{{rec}}/sync.json",
        calib=f"{WORK}/calib/{{rec}}/calibration.json",
        aligned=directory(f"{WORK}/{{rec}}/aligned"),
        render=directory(f"{WORK}/{{rec}}/render"),
        figs=[f"{WORK}/{{rec}}/qa/{f}.png" for f in ("event_rate", "sync", "valid_density")]
        + expand(f"{WORK}/{{{{rec}}}}/qa/preview_{{cam}}.png", cam=CAMERAS)
        + expand(f"{WORK}/calib/{{{{rec}}}}/overlay_{{cam}}.png", cam=CAMERAS),
    log:
        "logs/upstream/{rec}.log",
    run:
        import sys
        sys.path.insert(0, "@TESTS@")
        from helpers.export_intermediates import make_intermediates
        if Path(input[0]).read_bytes().startswith(b"BAD"):
            raise ValueError(f"recording {wildcards.rec}: bad bag {input[0]}")
        # big enough that its export runs for a while (the kill test catches it running)
        n = 2_000_000 if "big" in wildcards.rec else 3000
        make_intermediates(Path("."), wildcards.rec, seed=sum(map(ord, wildcards.rec)),
                           cameras=tuple(CAMERAS), n_events=n, write_bag=False)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        for f in output.figs:
            Path(f).parent.mkdir(parents=True, exist_ok=True)
            plt.imsave(f, [[0, 1], [1, 0]])
""".replace("@ROOT@", str(ROOT)).replace("@TESTS@", str(TESTS))


CONFIG = "version: '0.0.1'\ncameras: [davis, evk4]\n"


HEADER = "id\tsource\tenvironment\tlighting\n"


def _row(rec: str, env: str = "corridor") -> str:
    return f"{rec}\traw/{rec}.bag\t{env}\tbright\n"


def _setup(d: Path, recs: list[str], bad: tuple[str, ...] = (), extra_config: str = "") -> None:
    d.mkdir(parents=True, exist_ok=True)
    (d / "Snakefile").write_text(HARNESS)
    # The project's workflow profile, which Snakemake loads from beside the Snakefile.
    (d / "profiles" / "default").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(ROOT / "profiles" / "default" / "config.yaml",
                    d / "profiles" / "default" / "config.yaml")
    (d / "config.yaml").write_text(CONFIG + extra_config)
    (d / "raw").mkdir(exist_ok=True)
    envs = ("corridor", "office", "classroom")
    for rec in recs:
        bag = d / "raw" / f"{rec}.bag"
        if not bag.exists():
            prefix = b"BAD" if rec in bad else b"OK"
            bag.write_bytes(prefix + hashlib.sha256(rec.encode()).digest() * 64)
            bag.chmod(0o444)  # raw recordings are read-only
    (d / "sequences.tsv").write_text(HEADER + "".join(_row(r, envs[i % 3])
                                                      for i, r in enumerate(recs)))


def _smk(d: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run([SNAKEMAKE, "--cores", "1", "--quiet", "rules", *args], cwd=d,
                       capture_output=True, text=True, timeout=300)
    if check and r.returncode != 0:
        raise AssertionError(r.stdout[-3000:] + r.stderr[-3000:])
    return r


# The README's `snakemake --cores 2 data`, as a maintainer types it: no flags of a test's own.
README_COMMAND = ["--cores", "2", "data"]


def _build(d: Path, check: bool = True) -> subprocess.CompletedProcess:
    """The README's command in ``d``."""
    r = subprocess.run([SNAKEMAKE, *README_COMMAND], cwd=d, capture_output=True, text=True,
                       timeout=300)
    if check and r.returncode != 0:
        raise AssertionError(r.stdout[-3000:] + r.stderr[-3000:])
    return r


def _jobs(d: Path, *args: str) -> dict[str, int]:
    """The dry run's job counts per rule."""
    r = subprocess.run([SNAKEMAKE, "-n", "--cores", "1", *args], cwd=d, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = r.stdout + r.stderr
    _jobs.last_output = out  # for the assertion messages
    if "Nothing to be done" in out:
        return {}
    counts: dict[str, int] = {}
    in_table = False
    for line in out.splitlines():
        parts = line.split()
        if parts[:2] == ["job", "count"]:
            in_table = True
            continue
        if in_table and len(parts) == 2 and parts[1].isdigit():
            if parts[0] == "total":
                break
            counts[parts[0]] = int(parts[1])
    return counts


def _assert_same_release(a: Path, b: Path) -> None:
    """Identical SHA256SUMS, except for what the shared checkout may change in between.

    Other engineers commit while this runs, which changes manifest.json's code version and
    (with new config sections) its parameters; every other file must be byte-identical.
    """
    import json

    sa = (a / "release" / "0.0.1" / "SHA256SUMS").read_text().splitlines()
    sb = (b / "release" / "0.0.1" / "SHA256SUMS").read_text().splitlines()
    if sa == sb:
        return
    assert [x for x in sa if not x.endswith("manifest.json")] == \
        [x for x in sb if not x.endswith("manifest.json")]
    ma, mb = (json.loads((x / "release" / "0.0.1" / "manifest.json").read_text())
              for x in (a, b))
    for m in (ma, mb):
        for k in ("code_version", "config_hash", "parameters"):
            m.pop(k)
    assert ma == mb


def _raw_hashes(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((d / "raw").iterdir())}

