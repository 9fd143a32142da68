"""Scale benchmark side by side: every stage run by each variant in turn, on the same bags.

(Not a ``bench_*.py``: ``make bench`` runs those alone; this one needs trees to compare.)

    .venv/bin/python benchmarks/compare_scale.py --out /tmp/mmid-bench \\
        --variant start=/tmp/start-tree --variant now=. --variant voxel=.:voxel [--repeat 3]

A variant is ``NAME=TREE`` or ``NAME=TREE:MEMBER,...``: ``TREE`` a checkout of the project
(its ``src/``, ``config.yaml`` and ``benchmarks/bench_scale.py`` are used), the members after
the colon its ``export.deflate`` (``TREE:`` stores every member). The bags are those a
``bench_scale.py --out DIR`` run left in ``DIR/len_*`` (both lengths; synthesis is not redone).

Why not one ``bench_scale.py`` run per variant: on a shared box a slow spell of a few minutes
lands on one variant's whole run (two runs of the same code have differed by 40% in their
long-recording stages). Here each stage runs once for every variant, round after round, so a
slow spell touches all of them alike. Render and export run as a pair, so each export reads
its own variant's samples; the other stages read their inputs (ingest/, sync.json,
calibration.json) as the variant that last ran the stage before wrote them, so the trees must
agree on those formats (they are timed here, not compared). Then, twice, each variant
renders and exports the longer recording and its sample load time is measured. Each run is
``bench_scale.run_stage``
of the variant's tree (a fresh process); the report is ``bench_scale.summarize`` on the
medians, per variant, with bench_scale.py's default settings (bags made with other
``bench_scale.py`` flags are timed right but described with the defaults).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
PIPELINE = ("ingest", "sync", "calibrate", "reproject")  # then render and export, paired


def _tree_modules(tree: Path):  # noqa: ANN202 - the variant tree's own bench_scale
    sys.path[:0] = [str(tree / "benchmarks"), str(tree / "src")]
    import bench_scale

    from mmid.config import load_config

    return bench_scale, load_config


def _child(tree: Path, what: str, length: float, deflate: str, out: Path) -> None:
    bench_scale, load_config = _tree_modules(tree)
    d = out / f"len_{length:g}"
    if what == "load":
        print(json.dumps({c: bench_scale.sample_load_ms(d, "bench", c) for c in ("davis", "evk4")}))
        return
    config = load_config(tree / "config.yaml")
    if deflate != "default":
        config["export"]["deflate"] = [m for m in deflate.split(",") if m]
    print(json.dumps(bench_scale.run_stage(what, d, {"id": "bench"}, config)))


def _run(variant: tuple[Path, str], what: str, length: float, out: Path) -> object:
    tree, deflate = variant
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(tree), what,
           str(length), deflate, str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"{tree} {what} {length:g} s failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def _parse_variant(text: str) -> tuple[str, tuple[Path, str]]:
    name, sep, rest = text.partition("=")
    if not sep or not name:
        raise SystemExit(f"--variant {text!r}: expected NAME=TREE[:MEMBER,...]")
    tree, colon, members = rest.partition(":")
    tree_path = Path(tree).resolve()
    if not (tree_path / "benchmarks" / "bench_scale.py").exists():
        raise SystemExit(f"--variant {text!r}: {tree_path} is not a checkout of the project")
    return name, (tree_path, members if colon else "default")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="a bench_scale.py --out folder")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=TREE[:MEMBERS]")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--lengths", type=float, nargs=2, default=[2.0, 4.0])
    ap.add_argument("--results", type=Path, default=None, help="write the report here")
    ap.add_argument("--child", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        tree, what, length, deflate, out = args.child
        _child(Path(tree), what, float(length), deflate, Path(out))
        return 0
    if args.out is None or not args.variant:
        ap.error("--out and at least one --variant are required")
    parsed = [_parse_variant(v) for v in args.variant]
    variants = dict(parsed)
    if len(variants) < len(parsed):
        ap.error("--variant names must differ")
    for length in args.lengths:
        if not (args.out / f"len_{length:g}" / "truth.json").exists():
            raise SystemExit(f"{args.out}/len_{length:g}: no bags (run bench_scale.py --out first)")
    runs: dict[str, dict[float, dict[str, list]]] = {v: {} for v in variants}
    loads: dict[str, list] = {v: [] for v in variants}
    for length in args.lengths:
        for v in variants:
            runs[v][length] = {}
        for stage in PIPELINE:
            for _ in range(args.repeat):
                for v, spec in variants.items():
                    runs[v][length].setdefault(stage, []).append(_run(spec, stage, length, args.out))
            print(f"{length:g} s {stage}: " + ", ".join(
                f"{v} {[round(r[0], 1) for r in runs[v][length][stage]]}" for v in variants),
                flush=True)
        for _ in range(args.repeat):
            for v, spec in variants.items():
                for stage in ("render", "export"):
                    runs[v][length].setdefault(stage, []).append(_run(spec, stage, length,
                                                                      args.out))
        print(f"{length:g} s render, export: " + ", ".join(
            f"{v} {[round(r[0], 1) for r in runs[v][length]['render']]}" for v in variants),
            flush=True)
    longest = max(args.lengths)
    for _ in range(2):
        for v, spec in variants.items():
            for stage in ("render", "export"):
                _run(spec, stage, longest, args.out)
            loads[v].append(_run(spec, "load", longest, args.out))
    bench_scale, _ = _tree_modules(HERE.parent)
    report = [f"Variants: {', '.join(f'{v} = {t}, deflate {d}' for v, (t, d) in variants.items())}; "
              f"every stage {args.repeat} times per variant, in turns; sample loads two rounds.\n"]
    for v, spec in variants.items():
        rows = []
        for length in args.lengths:
            d = args.out / f"len_{length:g}"
            stages = {"synth": {"wall_s": float("nan"), "peak_mb": float("nan"),
                                "cpu_s": float("nan")}}
            for s, xs in runs[v][length].items():
                stages[s] = {"wall_s": statistics.median(x[0] for x in xs),
                             "peak_mb": max(x[1] for x in xs),
                             "cpu_s": statistics.median(x[2] for x in xs)}
            row = {"length_s": length, "stages": stages, **bench_scale.counts(d, "bench")}
            row["sample_load_ms"] = {c: {k: statistics.median(r[c][k] for r in loads[v])
                                         for k in ("ms", "np_ms", "mb")} for c in ("davis", "evk4")}
            rows.append(row)
        ns = argparse.Namespace(evk4_scale=1.0, depth_scale=1.0, evk4_threshold=0.5,
                                davis_threshold=0.27, sessions=5, repeat=args.repeat, dtypes=[],
                                deflate=None if spec[1] == "default" else spec[1].split(","))
        report.append(f"### {v}\n\n" + bench_scale.summarize(rows, ns, 0.2))
    text = "\n".join(report)
    print(text)
    if args.results:
        args.results.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
