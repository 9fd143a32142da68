"""Figures: a qualitative grid (input, prediction, ground truth per modality, as the dataset
paper's Fig. 1) and the training loss curves. PNGs carry no software or date metadata, so the
same numbers give the same bytes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from mmid.baseline.tables import MODALITY_LABEL  # noqa: E402

PNG_META = {"Software": None}


def input_image(modality: str, x: np.ndarray) -> tuple[np.ndarray, str | None]:
    """A released-layout (C, H, W) input as something imshow can draw, and its colormap."""
    if x.shape[0] == 3:
        img = np.transpose(x, (1, 2, 0)).astype(np.float64)
        lo, hi = float(img.min()), float(img.max())
        return ((img - lo) / (hi - lo) if hi > lo else np.zeros_like(img)), None
    if modality == "voxel":
        # Signed sum over the temporal bins: the net polarity per pixel.
        return x.sum(axis=0), "coolwarm"
    return x[0], "gray"


def _draw_input(ax: plt.Axes, modality: str, x: np.ndarray) -> None:
    img, cmap = input_image(modality, x)
    if cmap == "coolwarm":  # signed: zero in the middle of the colour scale
        m = float(np.abs(img).max()) or 1.0
        ax.imshow(img, cmap=cmap, vmin=-m, vmax=m, interpolation="nearest")
    else:
        ax.imshow(img, cmap=cmap, interpolation="nearest")


def qualitative_grid(path: Path, camera: str, examples: list[tuple], d_max: float,
                     split: str) -> None:
    """``examples``: (modality, input (C, H, W), prediction (H, W) m, ground truth (H, W) m)."""
    n = len(examples)
    fig, axes = plt.subplots(n, 3, figsize=(7.5, 1.9 * n + 0.8), squeeze=False,
                             layout="constrained")
    for row, (modality, x, pred, gt) in enumerate(examples):
        _draw_input(axes[row, 0], modality, x)
        axes[row, 1].imshow(pred, cmap="magma", vmin=0, vmax=d_max, interpolation="nearest")
        shown = np.ma.masked_where(~(gt > 0), gt)
        im = axes[row, 2].imshow(shown, cmap="magma", vmin=0, vmax=d_max,
                                 interpolation="nearest")
        axes[row, 0].set_ylabel(MODALITY_LABEL[modality], fontsize=8)
        for ax in axes[row]:
            ax.set_xticks([])
            ax.set_yticks([])
    for ax, title in zip(axes[0], ("input", "prediction", "ground truth"), strict=True):
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"{camera}: first {split} sample, depth 0-{d_max:g} m (invalid white)",
                 fontsize=9)
    fig.colorbar(im, ax=axes[-1, :].tolist(), location="bottom", shrink=0.5,
                 label="depth (m)")
    fig.savefig(path, dpi=100, metadata=PNG_META)
    plt.close(fig)


def loss_curves(path: Path, camera: str, histories: dict[str, list[dict]], metric: str) -> None:
    """Per modality: mean generator and discriminator losses per epoch, and the val metric."""
    names = list(histories)
    fig, axes = plt.subplots(len(names), 2, figsize=(8, 1.9 * len(names) + 0.4), squeeze=False,
                             layout="constrained")
    for row, m in enumerate(names):
        hist = histories[m]
        ep = [h["epoch"] for h in hist]
        ax = axes[row, 0]
        for key, label in (("g_total", "G total"), ("cycle", "cycle L1"),
                           ("identity", "identity L1"), ("d_z", "D_Z"), ("d_h", "D_H")):
            vals = [h[key] for h in hist]
            if all(v > 0 for v in vals):  # a log axis; the identity term may be off (0)
                ax.plot(ep, vals, marker="o", ms=2, lw=1, label=label)
        ax.set_ylabel(MODALITY_LABEL[m], fontsize=8)
        ax.set_yscale("log")
        ax.tick_params(labelsize=7)
        axes[row, 1].plot(ep, [h[f"val_{metric}"] for h in hist], marker="o", ms=2, lw=1,
                          color="k")
        axes[row, 1].tick_params(labelsize=7)
        for ax in axes[row]:
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0, 0].set_title("training losses (mean per epoch)", fontsize=9)
    axes[0, 1].set_title(f"val {metric}", fontsize=9)
    axes[0, 0].legend(fontsize=6, ncol=3)
    axes[-1, 0].set_xlabel("epoch", fontsize=8)
    axes[-1, 1].set_xlabel("epoch", fontsize=8)
    fig.suptitle(f"{camera}: CycleGAN training", fontsize=9)
    fig.savefig(path, dpi=100, metadata=PNG_META)
    plt.close(fig)
