"""Sample-file storage: today's layout against the one before it, on the same samples.

    python benchmarks/bench_sample_storage.py [PATH ...] [--every 5] [--rounds 3]

PATH: a release folder (its sample files taken camera by camera, over every recording; the
default is the demo's ``release/0.1.0``) or a folder of sample files (a release's
``recordings/{rec}/samples/{cam}/``, a render stage's ``work/{rec}/render/{cam}/``). Every
``--every``-th file's members are written again in two layouts, whichever the file holds: the
one before 0.1-mm depth steps (depth float32 metres, depth / rgb / eros stored, the five sparse
representations deflated at level 1) and today's defaults (the depth in uint32 steps, the
sparse representations at their support, ``SAMPLE_DEFAULTS``' members deflated at its level). Prints per member and per file the size of
each, their load times through ``mmid.dataset`` (``read_sample``: the depth in metres) and
through ``numpy.load`` (every member), interleaved file by file, medians over the rounds, and
the CPU time of writing each.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import statistics
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from mmid.dataset import read_sample
from mmid.formats import release_layout as layout
from mmid.formats.npz import write_sample
from mmid.formats.sample_layout import (
    SAMPLE_DEFAULTS,
    compact_members,
    deflated_members,
    depth_metres,
    depth_steps,
)

BEFORE_DEFLATED = ("acc", "sae", "behi", "tencode", "voxel")


def member_sizes(path: Path) -> dict[str, int]:
    with zipfile.ZipFile(path) as zf:
        return {i.filename.removesuffix(".npy"): i.compress_size for i in zf.infolist()}


def before_layout(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = dict(arrays)
    if "depth" in out:
        out["depth"] = depth_metres(out["depth"])
    return out


def today_layout(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The members in today's default layout, from the dense arrays."""
    out = dict(arrays)
    if "depth" in out and out["depth"].dtype.kind == "f":
        out["depth"] = depth_steps(out["depth"])
    return compact_members(out, SAMPLE_DEFAULTS["sparse"])


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return (time.perf_counter() - t0) * 1000


def _np_load_all(path: Path) -> None:
    with np.load(path) as z:
        for k in z.files:
            z[k]


def sample_sets(path: Path) -> dict[str, list[Path]]:
    """The sample files under ``path``, by camera for a release folder."""
    if (path / layout.RECORDINGS).is_dir():
        sets: dict[str, list[Path]] = {}
        for d in sorted((path / layout.RECORDINGS).glob(f"*/{layout.SAMPLES}/*/")):
            sets.setdefault(f"{path} {d.name}", []).extend(sorted(d.glob("*.npz")))
        return sets
    return {str(path): sorted(path.glob("*.npz"))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="*", type=Path, default=[Path("release/0.1.0")])
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    sets = {k: v for p in args.paths for k, v in sample_sets(p).items()}
    for d, all_files in sets.items():
        files = all_files[::args.every]
        if not files:
            raise SystemExit(f"{d}: no sample files")
        with tempfile.TemporaryDirectory() as tmp:
            pairs, cpu = [], {"before": 0.0, "now": 0.0}
            for k, f in enumerate(files):
                old, now = Path(tmp) / f"before{k:06d}.npz", Path(tmp) / f"now{k:06d}.npz"
                arrays = {k: v for k, v in read_sample(f).items()}
                before = before_layout(arrays)
                t0 = time.process_time()
                write_sample(old, before, [m for m in BEFORE_DEFLATED if m in arrays], 1)
                t1 = time.process_time()
                today = today_layout(arrays)  # the compaction is part of today's writing
                write_sample(now, today, [m for m in deflated_members(SAMPLE_DEFAULTS)
                                          if m in today], SAMPLE_DEFAULTS["deflate_level"])
                cpu["before"] += t1 - t0
                cpu["now"] += time.process_time() - t1
                pairs.append((old, now))
            sizes = {"before": {}, "now": {}}
            for old, now in pairs:
                for key, p in (("before", old), ("now", now)):
                    for m, n in member_sizes(p).items():
                        sizes[key][m] = sizes[key].get(m, 0) + n
            times = {(k, r): [] for k in ("before", "now") for r in ("mmid", "numpy")}
            for _ in range(args.rounds):
                for old, now in pairs:  # interleaved: the same page cache, the same load
                    for key, p in (("before", old), ("now", now)):
                        times[(key, "mmid")].append(_timed(read_sample, p))
                        times[(key, "numpy")].append(_timed(_np_load_all, p))
            n = len(pairs)
            print(f"## {d} ({n} files)")
            print("| member | before, kB a file | now, kB a file | now / before |")
            print("|---|---|---|---|")
            for m in sizes["now"]:
                b, a = sizes["before"].get(m, 0) / n / 1e3, sizes["now"][m] / n / 1e3
                ratio = f"{a / b:.2f}" if b else "-"
                print(f"| {m} | {b:.1f} | {a:.1f} | {ratio} |")
            tb = sum(sizes["before"].values()) / n / 1e6
            ta = sum(sizes["now"].values()) / n / 1e6
            print(f"| **file** | {tb:.3f} MB | {ta:.3f} MB | {ta / tb:.2f} |")
            for r, label in (("mmid", "mmid.dataset read_sample"), ("numpy", "numpy.load")):
                b = statistics.median(times[("before", r)])
                a = statistics.median(times[("now", r)])
                print(f"load, {label}: before {b:.2f} ms, now {a:.2f} ms ({a / b:.2f}x)")
            b, a = cpu["before"] / n * 1000, cpu["now"] / n * 1000
            print(f"write (CPU): before {b:.1f} ms, now {a:.1f} ms a file ({a / b:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
