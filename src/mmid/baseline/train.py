"""Training one CycleGAN (one modality, one camera): epochs, checkpoints, resume, selection.

After every epoch the full training state (networks, optimizers, history pools, loss history)
is written to ``last.pt`` in the model's work folder, and G_H->Z's weights to ``best.pt`` when
the epoch is the best so far on the val split. A restarted run whose checkpoint matches the
configuration and the data (a fingerprint of both) carries on after the last finished epoch;
anything else starts afresh. Raising ``epochs`` and rerunning continues a finished model, since
nothing in the training depends on the total number of epochs.

Which generator is returned is the protocol's (:mod:`mmid.baseline.protocol`): the final
epoch's, or the best on val. Both are tracked whatever the protocol, so a finished model can
be reported either way from its checkpoints.

Batches: each epoch draws a permutation of the train samples for H and an independent one for
Z (the reference's unaligned sampling: CycleGAN does not use the pairing), both from a generator
seeded by (seed, epoch), so an epoch's batches do not depend on how the run got there.
"""

from __future__ import annotations

import hashlib
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from mmid.baseline.data import depth_from_output
from mmid.baseline.metrics import depth_metrics, mean_metrics
from mmid.baseline.model import CycleGAN
from mmid.formats.files import atomic_path, dumps_json
from mmid.progress import Progress

log = logging.getLogger(__name__)

LOSS_NAMES = ("g_total", "g_adv_hz", "g_adv_zh", "cycle", "identity", "d_z", "d_h")
# Selection metrics on the val split and whether higher is better.
SELECT = {"rmse": False, "mse": False, "mae": False, "abs_rel": False, "si_log": False,
          "rmse_m": False, "psnr": True, "ssim": True, "ncc": True, "delta1": True}
# Options that shape the training; the fingerprint of a checkpoint covers them (not epochs).
TRAIN_KEYS = ("ngf", "ndf", "n_blocks", "n_layers_d", "pool_size", "lr_g", "lr_d", "beta1",
              "beta2", "lambda_cyc", "lambda_id", "identity_mismatch", "batch_size", "seed",
              "width", "height", "d_max", "min_depth", "select_metric")


@dataclass
class Trained:
    model: CycleGAN
    history: list[dict] = field(default_factory=list)  # per epoch: losses and val metric
    best_epoch: int = 0
    best_value: float = math.nan
    reported_epoch: int = 0  # the epoch whose G_H->Z the model holds


def fingerprint(options: dict, tensors: list[torch.Tensor]) -> str:
    h = hashlib.sha256(dumps_json({k: options[k] for k in TRAIN_KEYS}).encode())
    for t in tensors:
        h.update(str(tuple(t.shape)).encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def predict_depth(model: CycleGAN, h: torch.Tensor, d_max: float, batch: int) -> np.ndarray:
    """G_H->Z on every sample, in metres (N, H, W)."""
    out = [depth_from_output(model.predict(h[i:i + batch].to(model.device)), d_max)
           for i in range(0, len(h), batch)]
    return np.concatenate(out) if out else np.zeros((0, *h.shape[2:]), np.float32)


def evaluate(pred_m: np.ndarray, gt_m: np.ndarray, options: dict) -> list[dict[str, float]]:
    return [depth_metrics(p, g, options["d_max"], options["min_depth"], options["cutoffs"])
            for p, g in zip(pred_m, gt_m, strict=True)]


def _save(path: Path, obj: dict) -> None:
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def _is_better(value: float, best: float, higher: bool) -> bool:
    if not math.isfinite(value):
        return False
    if not math.isfinite(best):
        return True
    return value > best if higher else value < best


def train_model(label: str, h: torch.Tensor, z: torch.Tensor, val_h: torch.Tensor,
                val_depth_m: np.ndarray, options: dict, work_dir: Path, device: torch.device,
                seed: int, final: bool = False) -> Trained:
    """Train (or resume) one model; returns it with G_H->Z of the final epoch (``final``) or
    of the best epoch on val.

    ``h`` (N, C, H, W) and ``z`` (N, 1, H, W) are the scaled train tensors, ``val_h`` the val
    inputs and ``val_depth_m`` their depth in metres. Without val samples the last epoch is
    the best one.
    """
    metric = options["select_metric"]
    higher = SELECT[metric]
    epochs, batch = options["epochs"], options["batch_size"]
    fp = fingerprint({**options, "seed": seed}, [h, z, val_h, torch.from_numpy(val_depth_m)])
    work_dir.mkdir(parents=True, exist_ok=True)
    last_path, best_path = work_dir / "last.pt", work_dir / "best.pt"

    torch.manual_seed(seed)
    model = CycleGAN(h.shape[1], options, device, seed)
    result = Trained(model)
    start = 1
    if last_path.exists():
        state = torch.load(last_path, map_location=device, weights_only=False)
        if state.get("fingerprint") == fp and best_path.exists() and state["epoch"] > epochs:
            # its final generator and its history are of a longer run than this one's
            log.info("%s: checkpoint %s is past epoch %d; training afresh", label, last_path,
                     epochs)
        elif state.get("fingerprint") == fp and best_path.exists():
            model.load_state_dict(state["model"])
            result.history = state["history"]
            result.best_epoch, result.best_value = state["best_epoch"], state["best_value"]
            start = state["epoch"] + 1
            log.info("%s: resuming after epoch %d from %s", label, state["epoch"], last_path)
        else:
            log.info("%s: checkpoint %s is for other options or data; training afresh",
                     label, last_path)

    n = len(h)
    for epoch in range(start, epochs + 1):
        t0 = time.monotonic()
        rng = np.random.default_rng([seed, epoch])
        order_h, order_z = rng.permutation(n), rng.permutation(n)
        sums = dict.fromkeys(LOSS_NAMES, 0.0)
        steps = 0
        progress = Progress(f"{label} epoch {epoch}/{epochs}", total=n, logger=log)
        for i in range(0, n, batch):
            hb = h[order_h[i:i + batch]].to(device)
            zb = z[order_z[i:i + batch]].to(device)
            losses = model.train_step(hb, zb)
            for k in LOSS_NAMES:
                sums[k] += losses[k]
            steps += 1
            progress.update(len(hb))
        train_s = time.monotonic() - t0
        row: dict = {"epoch": epoch, **{k: v / max(steps, 1) for k, v in sums.items()}}
        value = math.nan
        if len(val_h):
            pred = predict_depth(model, val_h, options["d_max"], batch)
            value = mean_metrics(evaluate(pred, val_depth_m, options), [metric])[metric]
        row[f"val_{metric}"] = value
        result.history.append(row)
        # Without val samples the last epoch is chosen; an undefined (NaN) val metric keeps
        # the first epoch until a defined value replaces it.
        best = (not len(val_h) or result.best_epoch == 0
                or _is_better(value, result.best_value, higher))
        if best:
            result.best_epoch, result.best_value = epoch, value
            _save(best_path, {"epoch": epoch, "value": value, "G_hz": model.G_hz.state_dict()})
        _save(last_path, {"fingerprint": fp, "epoch": epoch, "model": model.state_dict(),
                          "history": result.history, "best_epoch": result.best_epoch,
                          "best_value": result.best_value})
        log.info("%s epoch %d/%d: G %.4f (cycle %.4f, identity %.4f) D_Z %.4f D_H %.4f; "
                 "val %s %.4f%s; %.1f s, %.1f samples/s", label, epoch, epochs, row["g_total"],
                 row["cycle"], row["identity"], row["d_z"], row["d_h"], metric, value,
                 " (best)" if best else "", time.monotonic() - t0, n / max(train_s, 1e-9))

    result.reported_epoch = epochs if final else result.best_epoch
    if not final and result.best_epoch:
        best_state = torch.load(best_path, map_location=device, weights_only=False)
        model.G_hz.load_state_dict(best_state["G_hz"])
    log.info("%s: reporting epoch %d (best on val: epoch %d, %s %.4f)", label,
             result.reported_epoch, result.best_epoch, metric, result.best_value)
    return result
