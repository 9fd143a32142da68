"""Loading a release in PyTorch: ``ReleaseDataset`` against the plain reader, in samples/s.

Per camera, on every sample of one split:

1. all the members of each sample file: the plain reader (``Release.sample``, numpy arrays)
   and ``ReleaseDataset[i]`` (tensors) in turns, sample by sample (which goes first alternates),
   one round to warm the page cache and then ``--rounds`` rounds; the median round of each.
   The target: the Dataset at most 10% slower per sample at 0 workers.
2. the raw events of each sample's window: ``Release.events`` against the Dataset's
   ``events`` modality, the same way.
3. a ``DataLoader`` pass over the split (all members, ``--batch`` items, ``collate``) at 0
   and at ``--workers`` workers, the workers' start included; the median of ``--rounds``.

    .venv/bin/python benchmarks/bench_dataset.py /work/after/release/0.1.0 --split train

Wall-clock figures on a shared machine: compare the columns of one run, not runs.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from mmid.dataset import Release, ReleaseDataset, collate, open_release
from mmid.dataset.torch_dataset import MODALITIES


def interleaved(n: int, plain, ours, rounds: int) -> tuple[float, float]:
    """Median per-round samples/s of ``plain(i)`` and ``ours(i)`` over ``i < n``, in turns."""
    rates: dict[str, list[float]] = {"plain": [], "ours": []}
    for r in range(rounds + 1):
        spent = {"plain": 0.0, "ours": 0.0}
        for i in range(n):
            pair = (("plain", plain), ("ours", ours))
            for name, fn in pair if (i + r) % 2 == 0 else pair[::-1]:
                t0 = time.perf_counter()
                fn(i)
                spent[name] += time.perf_counter() - t0
        if r:  # round 0 warms the page cache and the event tables
            for name in rates:
                rates[name].append(n / spent[name])
    return statistics.median(rates["plain"]), statistics.median(rates["ours"])


def loader_rate(ds: ReleaseDataset, batch: int, workers: int, rounds: int) -> float:
    rates = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in DataLoader(ds, batch_size=batch, num_workers=workers, collate_fn=collate):
            pass
        rates.append(len(ds) / (time.perf_counter() - t0))
    return statistics.median(rates)


def bench_camera(rel: Release, args: argparse.Namespace, cam: str) -> None:
    rec0 = rel.splits[args.split][0]
    desc = {r: json.loads((rel.recording_dir(r) / f"samples/{cam}.json").read_text())
            for r in rel.splits[args.split]}
    # the modalities the files hold (their support, a storage member, is not one)
    members = [m for m in desc[rec0]["members"] if m in MODALITIES]
    t0 = time.perf_counter()
    ds = ReleaseDataset(args.release, args.split, [cam], members)
    made = time.perf_counter() - t0
    keys = ds.keys
    mb = sum((rel.recording_dir(k.recording) / f"samples/{cam}/{k.sample:06d}.npz")
             .stat().st_size for k in keys) / 1e6
    print(f"\n{cam}: {len(ds)} samples ({mb:.0f} MB of sample files), members "
          f"{', '.join(members)}; the Dataset made in {made:.2f} s (sha256 of every file it "
          "reads)", flush=True)
    head = f"  {'':30} {'plain reader':>14} {'ReleaseDataset':>16} {'Dataset time/sample':>20}"
    print(head, flush=True)

    def row(what: str, plain: float, ours: float) -> None:
        print(f"  {what:30} {plain:10.1f} s/s {ours:12.1f} s/s {100 * (plain / ours - 1):+19.1f}%",
              flush=True)

    row("all members, 0 workers", *interleaved(
        len(ds), lambda i: rel.sample(keys[i].recording, cam, keys[i].sample),
        lambda i: ds[i], args.rounds))
    ev = ReleaseDataset(args.release, args.split, [cam], ["events"])
    window = {r: d["render"]["window_us"] for r, d in desc.items()}
    row("events of the window, 0 workers", *interleaved(
        len(ev), lambda i: rel.events(keys[i].recording, cam,
                                      keys[i].t_ref_us - window[keys[i].recording],
                                      keys[i].t_ref_us),
        lambda i: ev[i], args.rounds))
    for workers in (0, args.workers):
        rate = loader_rate(ds, args.batch, workers, args.rounds)
        print(f"  DataLoader, batch {args.batch}, {workers} workers: {rate:8.1f} samples/s "
              "(all members, collate, the workers' start included)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("release", type=Path, nargs="?", default=Path("release/0.1.0"))
    ap.add_argument("--split", default="train")
    ap.add_argument("--cameras", nargs="+", default=["davis", "evk4"])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f}, torch {torch.__version__}; release {args.release}, "
          f"split {args.split}, {args.rounds} rounds (medians; s/s = samples/s)", flush=True)
    rel = open_release(args.release)
    for cam in args.cameras:
        bench_camera(rel, args, cam)
    print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
