"""The reproject stage's QA figure: valid-pixel density of the reprojected depth per frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmid.formats.files import atomic_path


def plot_density(figure: Path, fractions: dict[str, np.ndarray], t_ref: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3), dpi=100)
    t = (t_ref - t_ref[0]) / 1e6 if t_ref.size else t_ref
    for cam, f in fractions.items():
        ax.plot(t, 100 * f, label=cam, lw=1)
    ax.set_xlabel("time since first depth frame [s]")
    ax.set_ylabel("valid depth pixels [%]")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title("reprojected depth: valid-pixel density per frame")
    fig.tight_layout()
    with atomic_path(figure) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
