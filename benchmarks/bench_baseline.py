"""Training throughput of the CycleGAN baseline, in samples per second, on this machine.

For each configuration (the tests' tiny one, the shipped demo default and the full-size
Table III one) and input channel count, it times ``CycleGAN.train_step`` (eq. 11 with the
history pools and the identity term) side by side with a reference: the bare step of the
same four networks (LSGAN adversarial and cycle terms only, no pool, no identity), so the
figure separates the model's cost from the training loop's. Then one end-to-end
``run_baseline_on`` (loading, scaling, training, val selection, checkpoints, test metrics and
figures) on an in-memory source of datasets at the demo size.

    .venv/bin/python benchmarks/bench_baseline.py [--quick] [--threads 1,2] [--full]

The full-size configuration is timed only with ``--full`` (on a CPU, at batch 1: batch 8
needs about 14 GB of activations and is a GPU's job).

Wall-clock and CPU seconds are both printed: on a shared machine wall time includes waiting.
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from mmid.baseline import baseline_options, run_baseline_on
from mmid.baseline.model import CycleGAN, lsgan_loss
from mmid.dataset import SampleKey

CONFIGS = {
    "tests 32x24 ngf4 b1": {"width": 32, "height": 24, "ngf": 4, "ndf": 4, "n_blocks": 1,
                            "batch_size": 2},
    "demo 64x48 ngf8 b2": {"width": 64, "height": 48, "ngf": 8, "ndf": 8, "n_blocks": 2,
                           "batch_size": 4},
    "full 256x192 ngf64 b9": {"width": 256, "height": 192, "ngf": 64, "ndf": 64, "n_blocks": 9,
                              "batch_size": 8},
}


def bare_step(m: CycleGAN, h: torch.Tensor, z: torch.Tensor) -> None:
    """The reference: one plain CycleGAN step of the same networks, nothing else."""
    fake_z, fake_h = m.G_hz(h), m.G_zh(z)
    m.opt_g.zero_grad()
    loss = (lsgan_loss(m.D_z(fake_z), True) + lsgan_loss(m.D_h(fake_h), True)
            + 10 * (torch.mean(torch.abs(m.G_zh(fake_z) - h))
                    + torch.mean(torch.abs(m.G_hz(fake_h) - z))))
    loss.backward()
    m.opt_g.step()
    m.opt_d.zero_grad()
    loss_d = (lsgan_loss(m.D_z(z), True) + lsgan_loss(m.D_z(fake_z.detach()), False)
              + lsgan_loss(m.D_h(h), True) + lsgan_loss(m.D_h(fake_h.detach()), False))
    loss_d.backward()
    m.opt_d.step()


def timed(fn, batch: int, min_s: float, max_steps: int) -> tuple[float, float]:
    fn()  # warm-up (allocations, kernel selection)
    t0, c0, n = time.perf_counter(), time.process_time(), 0
    while n < max_steps and (time.perf_counter() - t0 < min_s or n < 2):
        fn()
        n += 1
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return n * batch / wall, n * batch / cpu


def bench_steps(quick: bool, device: torch.device, threads: int, full_size: bool) -> None:
    torch.set_num_threads(threads)
    print(f"-- {threads} torch thread(s)", flush=True)
    print(f"{'configuration':24} {'C':>2} {'ours s/s':>9} {'bare s/s':>9} "
          f"{'ours /CPU-s':>11} {'bare /CPU-s':>11}", flush=True)
    for name, cfg in CONFIGS.items():
        full = name.startswith("full")
        if full and not full_size:
            continue
        for channels in ((1, 3) if not quick else (1,)):
            if full and device.type == "cpu" and channels != 1:
                continue
            o = {**baseline_options(cfg), "pool_size": 50}
            torch.manual_seed(0)
            m = CycleGAN(channels, o, device, seed=0)
            b = cfg["batch_size"]
            if full and device.type == "cpu":
                # Batch 8 at full size holds about 14 GB of activations: a GPU's job. On the
                # CPU one sample per step shows the cost without exhausting the machine.
                b = 1
            h = torch.rand(b, channels, cfg["height"], cfg["width"], device=device) * 2 - 1
            z = torch.rand(b, 1, cfg["height"], cfg["width"], device=device) * 2 - 1
            steps = 1 if full and device.type == "cpu" else 200
            min_s = 1.0 if quick else 4.0
            ours = timed(lambda: m.train_step(h, z), b, min_s, steps)  # noqa: B023
            bare = timed(lambda: bare_step(m, h, z), b, min_s, steps)  # noqa: B023
            label = f"{name} (batch {b})" if b != cfg["batch_size"] else name
            print(f"{label:24} {channels:>2} {ours[0]:9.2f} {bare[0]:9.2f} {ours[1]:11.2f} "
                  f"{bare[1]:11.2f}", flush=True)


def bench_end_to_end(quick: bool, threads: int) -> None:
    n_train, per_rec = (24, 12) if quick else (96, 24)
    splits = {"train": [f"tr{i}" for i in range(n_train // per_rec)], "val": ["va"],
              "test": ["te"]}
    rng = np.random.default_rng(0)
    base = (1 + 4 * rng.random((60, 80))).astype(np.float32)

    class Memory(Dataset):
        """ReleaseDataset's items (one camera, the input and the depth), made in memory."""

        def __init__(self, split: str, camera: str, modality: str) -> None:
            self.keys = [SampleKey(r, k, 0) for r in splits[split] for k in range(per_rec)]
            self.camera, self.modality = camera, modality

        def __len__(self) -> int:
            return len(self.keys)

        def __getitem__(self, i: int) -> dict:
            rec, k, _ = self.keys[i]
            d = np.roll(base, k, axis=1)
            x = (np.abs(np.diff(d, axis=1, prepend=0)) > 1).astype(np.uint8)
            return {"recording": rec, "sample": k,
                    self.camera: {self.modality: torch.from_numpy(x),
                                  "depth": torch.from_numpy(d)}}

    opts = {**CONFIGS["demo 64x48 ngf8 b2"], "modalities": ["behi"], "cameras": ["davis"],
            "epochs": 2, "train_every": 1, "threads": threads}
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        run_baseline_on(Memory, Path(tmp) / "out", {**opts, "work_dir": f"{tmp}/work"})
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = n_train * opts["epochs"]
    print(f"end to end, {threads} thread(s) (demo size, 1 model, {n_train} train + {2 * per_rec} val/test samples, "
          f"{opts['epochs']} epochs): {wall:.1f} s wall, {cpu:.1f} s CPU, "
          f"{steps / wall:.1f} train samples/s wall, {steps / cpu:.1f} per CPU-s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer cases, shorter timings")
    ap.add_argument("--threads", default="1,2", help="torch thread counts to compare")
    ap.add_argument("--full", action="store_true", help="also time the full-size model")
    args = ap.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    gpu = torch.cuda.get_device_name(0) if device.type == "cuda" else "none"
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f}, torch {torch.__version__}, GPU: {gpu}", flush=True)
    for threads in (int(t) for t in args.threads.split(",")):
        bench_steps(args.quick, device, threads, args.full)
        bench_end_to_end(args.quick, threads)
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
