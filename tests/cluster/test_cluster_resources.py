"""Each rule's cluster request: the measured table, its margins, and a retry's memory."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from mmid.cluster import load_resources, retry_mem_mb
from mmid.cluster.resources import (
    JOB_OVERHEAD_MB,
    MEM_FACTOR,
    RUNTIME_FACTOR,
    derive,
    measure,
    render_table,
)
from mmid.errors import ClusterUnfit

ROOT = Path(__file__).resolve().parents[2]
HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def bench(path: Path, s: float, rss: float, cpu: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + f"{s}\t0:00:01\t{rss}\t0\t0\t0\t0\t0\t0\t{cpu}\n")


def test_every_rule_with_resources_has_an_entry():
    table = load_resources(ROOT / "workflow" / "resources.yaml")
    rules_text = "".join(p.read_text() for p in (ROOT / "workflow" / "rules").glob("*.smk"))
    asked = set(re.findall(r'RESOURCES\["(\w+)"\]', rules_text)) \
        | set(re.findall(r'mem_mb\("(\w+)"\)', rules_text))
    assert asked and asked <= set(table)
    # every rule that declares resources takes them from the table, none a number of its own
    assert not re.search(r"mem_mb=\d", rules_text)


def test_the_table_is_what_the_margins_give_of_its_measurements():
    import yaml

    doc = yaml.safe_load((ROOT / "workflow" / "resources.yaml").read_text())["rules"]
    for rule, entry in doc.items():
        assert "measured" in entry, f"{rule}: no measured figures"
        want = derive(entry["measured"], rule)
        assert {k: entry[k] for k in want} == want, rule


def test_margins_from_benchmark_files(tmp_path):
    bench(tmp_path / "render" / "a.tsv", s=50.0, rss=400.0, cpu=45.0)
    bench(tmp_path / "render" / "b.tsv", s=70.0, rss=300.0, cpu=30.0)
    bench(tmp_path / "release" / "0.1.0.tsv", s=2.0, rss=100.0, cpu=1.0)
    bench(tmp_path / "baseline" / "0.1.0.tsv", s=300.0, rss=700.0, cpu=500.0)
    m = measure(tmp_path)
    assert set(m) == {"render", "release_data", "baseline"}
    assert m["render"]["max_rss_mb"] == 400.0 and m["render"]["max_wall_s"] == 70.0
    r = derive(m["render"], "render")
    assert r["mem_mb"] >= MEM_FACTOR * 400 + JOB_OVERHEAD_MB and r["mem_mb"] % 64 == 0
    assert r["runtime"] >= RUNTIME_FACTOR * 70 / 60 and r["threads"] == 1
    assert "threads" not in derive(m["baseline"], "baseline")  # a config setting
    assert derive(m["baseline"], "baseline")["runtime"] == 15
    text = render_table(m, "test")
    out = tmp_path / "resources.yaml"
    out.write_text(text)
    assert load_resources(out)["render"].mem_mb == r["mem_mb"]


def test_a_new_rule_is_measured_alone_and_the_others_keep_their_rows(tmp_path):
    import subprocess
    import sys

    bench(tmp_path / "old" / "render" / "a.tsv", s=50.0, rss=400.0, cpu=45.0)
    bench(tmp_path / "old" / "sync" / "a.tsv", s=20.0, rss=200.0, cpu=5.0)
    table = tmp_path / "resources.yaml"
    table.write_text(render_table(measure(tmp_path / "old"), "build A"))
    bench(tmp_path / "new" / "render" / "a.tsv", s=5.0, rss=100.0, cpu=4.0)
    bench(tmp_path / "new" / "sync_session" / "a.tsv", s=1.0, rss=90.0, cpu=0.5)
    tool = [sys.executable, str(ROOT / "tools" / "resources_from_benchmarks.py"),
            str(tmp_path / "new"), "--out", str(table), "--only", "sync_session"]
    refused = subprocess.run(tool, capture_output=True, text=True)
    assert refused.returncode != 0 and "--source" in refused.stderr
    subprocess.run([*tool, "--source", "build A; sync_session from build B"], check=True,
                   capture_output=True)
    got = load_resources(table)
    assert set(got) == {"render", "sync", "sync_session"}
    assert got["render"].mem_mb == derive({"max_rss_mb": 400.0, "max_wall_s": 50.0,
                                           "max_cpu_per_wall": 0.9}, "render")["mem_mb"]
    assert "sync_session from build B" in table.read_text()
    missing = subprocess.run([*tool[:-1], "export", "--source", "x"], capture_output=True,
                             text=True)
    assert missing.returncode != 0 and "no benchmarks of ['export']" in missing.stderr


def test_a_retry_gets_twice_the_memory_once():
    assert [retry_mem_mb(900, a) for a in (1, 2)] == [900, 1800]


@pytest.mark.parametrize(("text", "says"), [
    ("rules: {}\n", "no 'rules' table"),
    ("rules: {render: {mem_mb: 0, runtime: 5}}\n", "rules.render.mem_mb must be a positive"),
    ("rules: {render: {mem_mb: 100}}\n", "rules.render.runtime must be a positive"),
    ("rules: {render: 3}\n", "rules.render is not a mapping"),
])
def test_a_bad_table_is_named(tmp_path, text, says):
    p = tmp_path / "resources.yaml"
    p.write_text(text)
    with pytest.raises(ClusterUnfit, match=re.escape(says)) as e:
        load_resources(p)
    assert str(p) in str(e.value)


def test_a_bad_benchmark_file_is_named(tmp_path):
    p = tmp_path / "render" / "a.tsv"
    p.parent.mkdir()
    p.write_text("s\tmax_rss\n1.0\n")
    with pytest.raises(ClusterUnfit, match="a.tsv"):
        measure(tmp_path)


def test_a_jobs_log_gives_its_exact_peak_and_cpu_over_the_sampled_ones(tmp_path):
    from mmid.runtime import RESOURCES_LINE

    bench_dir, logs = tmp_path / "benchmarks" / "out", tmp_path / "logs"
    # a short job Snakemake sampled too late: its benchmark says 12 MB, its log 412
    bench(bench_dir / "render" / "a.tsv", s=4.0, rss=12.0, cpu=0.5)
    bench(bench_dir / "render" / "b.tsv", s=3.0, rss=300.0, cpu=2.0)  # no log: as sampled
    (logs / "render").mkdir(parents=True)
    (logs / "render" / "a.log").write_text(
        "... INFO mmid.render.stage: done\n... INFO mmid: " + RESOURCES_LINE.format(
            cpu_s=3.5, max_rss_mb=412.0, read_mb=1.0, written_mb=2.0) + "\n")
    m = measure(bench_dir, logs)["render"]
    assert m["max_rss_mb"] == 412.0 and m["max_cpu_s"] == 3.5 and m["sum_cpu_s"] == 5.5
    assert measure(bench_dir)["render"]["max_rss_mb"] == 300.0  # without the logs


def test_a_larger_job_asks_for_proportionally_more_time(tmp_path):
    from mmid.cluster.resources import RuleResources
    from mmid.runtime import JOB_SIZE_LINE, RESOURCES_LINE

    bench_dir, logs = tmp_path / "benchmarks" / "out", tmp_path / "logs"
    (logs / "render").mkdir(parents=True)
    for job, wall, size in (("a", 40.0, 200.0), ("b", 10.0, 20.0)):
        bench(bench_dir / "render" / f"{job}.tsv", s=wall, rss=300.0, cpu=wall)
        (logs / "render" / f"{job}.log").write_text(
            "... INFO mmid: " + JOB_SIZE_LINE.format(size=size) + "\n... INFO mmid: "
            + RESOURCES_LINE.format(cpu_s=wall, max_rss_mb=300.0, read_mb=1.0,
                                    written_mb=1.0) + "\n")
    m = measure(bench_dir, logs)["render"]
    assert m["size"] == 200.0  # the longest job's: its start-up the smallest share
    r = derive(m, "render")
    assert r["seconds_per_size"] == 0.2 and r["runtime"] == 5
    table = tmp_path / "resources.yaml"
    table.write_text(render_table({"render": m}, "test"))
    got = load_resources(table)["render"]
    assert got == RuleResources(mem_mb=r["mem_mb"], runtime=5, threads=1, seconds_per_size=0.2)
    # a job like the measured ones, or of unknown size, asks the table's; 100x as large, 100x
    assert got.runtime_for(200.0) == got.runtime_for(None) == got.runtime_for(0.0) == 5
    assert got.runtime_for(20_000.0) == round(RUNTIME_FACTOR * 0.2 * 20_000 / 60) == 200
    assert got.runtime_for(20_001.0) == 201
    # a table without the rate (a rule whose jobs log no size) asks the same for every job
    assert RuleResources(mem_mb=100, runtime=7).runtime_for(1e9) == 7


def test_a_jobs_size_is_its_inputs_bytes_directories_included(tmp_path):
    from mmid.runtime import input_size_mb

    (tmp_path / "d" / "sub").mkdir(parents=True)
    (tmp_path / "d" / "sub" / "x.bin").write_bytes(b"\0" * 1_500_000)
    (tmp_path / "f.bin").write_bytes(b"\0" * 500_000)
    assert input_size_mb([tmp_path / "d", tmp_path / "f.bin", tmp_path / "missing"]) == 2.0


def test_synthesis_asks_for_time_by_the_rays_it_casts(tmp_path):
    import subprocess

    from helpers.tiny_release import tiny_config

    def asked(duration_s: float) -> int:
        d = tmp_path / f"d{duration_s:g}"
        d.mkdir()
        config = tiny_config(f"{ROOT}/calibration/rig.yaml")
        (d / "config.yaml").write_text(config.replace("duration_s: 3.0",
                                                      f"duration_s: {duration_s}"))
        (d / "sequences.tsv").write_text("id\tsource\tenvironment\tlighting\tseed\n"
                                         "r\tsynth:ros1\toffice\tbright\t1\n")
        out = subprocess.run([str(Path(sys.executable).parent / "snakemake"), "-n", "--cores",
                              "1", "--snakefile", str(ROOT / "Snakefile"), "--directory", str(d),
                              "data/synthetic/r/truth.json"],
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
        return int(re.search(r"rule synth:.*?runtime=(\d+)", out.stdout, re.S).group(1))

    synth = load_resources(ROOT / "workflow" / "resources.yaml")["synth"]
    assert synth.seconds_per_size
    assert asked(3.0) == synth.runtime  # smaller than the measured recordings
    assert asked(300.0) >= 5 * synth.runtime  # 100x the rays of the 3-s recording
