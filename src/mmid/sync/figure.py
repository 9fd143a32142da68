"""The QA figure of a recording's clock mappings (``qa/sync.png``, or ``*.failed.png`` next to
it when the gate refused them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmid.formats.files import atomic_path
from mmid.sync.estimators import Estimate
from mmid.sync.gate import render


def plot_sync(estimates: list[Estimate], path: Path, title: str) -> None:
    """Correlation curves with their peaks (left) and per-window offsets with the drift fit
    (right), one row per mapping; written atomically as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = max(len(estimates), 1)
    fig, axes = plt.subplots(rows, 2, figsize=(12, 3.2 * rows), squeeze=False)
    for (ax_c, ax_w), est in zip(axes, estimates, strict=False):
        ax_c.plot(est.offsets_us / 1e6, est.ncc, lw=0.8)
        if est.peak is not None:
            p = est.peak
            ax_c.plot([p.offset_us / 1e6], [p.height], "rv",
                      label=f"peak {p.height:.3f} at {p.offset_us / 1e3:+.3f} ms")
            ax_c.plot([p.second_offset_us / 1e6], [p.second], "kx",
                      label=f"second {p.second:.3f} (ratio {p.ratio:.2f})")
            ax_c.legend(fontsize=7, loc="lower right")
        ax_c.set_title(est.name, fontsize=9)
        ax_c.set_xlabel("offset t_ref - t_sensor (s)")
        ax_c.set_ylabel("normalized correlation")
        w = est.windows
        if w is None:
            ax_w.axis("off")
            ax_w.text(0.02, 0.5, f"{est.name}:\noffset only (a check on the lobe, no drift of "
                      "its own)", transform=ax_w.transAxes, fontsize=8)
        elif w.ok.size:
            t0 = float(w.t_sensor.min())
            finite = w.offset_us[np.isfinite(w.offset_us)]
            mid = est.fit.c0 if est.fit is not None else \
                float(np.median(finite)) if finite.size else 0.0
            x = (w.t_sensor - t0) / 1e6
            ax_w.plot(x[w.ok], w.offset_us[w.ok] - mid, "o", ms=3, label="window offsets")
            if not w.ok.any():
                ax_w.text(0.5, 0.5, "no window with a clear peak", transform=ax_w.transAxes,
                          ha="center")
            if (~w.ok).any():
                ax_w.plot(x[~w.ok], np.zeros((~w.ok).sum()), "rx", ms=4,
                          label="rejected windows")
            if est.fit is not None:
                xx = np.array([w.t_sensor.min(), w.t_sensor.max()])
                yy = est.fit.c0 + est.fit.slope * (xx - est.fit.t_mid) - mid
                ax_w.plot((xx - t0) / 1e6, yy, "k-",
                          label=f"fit: drift {est.fit.slope * 1e6:+.2f} ppm, "
                                f"residual {est.fit.residual_us:.0f} us")
            ax_w.legend(fontsize=7)
        if w is not None:
            ax_w.set_xlabel("time since the first window (s, sensor clock)")
            ax_w.set_ylabel("offset - offset at mid (us)")
        if est.failures:
            ax_w.set_title("FAILED: " + render(est.failures, "; ")[:110], fontsize=7, color="red")
    fig.suptitle(title, fontsize=10)
    # Fixed margins: tight_layout would draw the figure once more just to measure it.
    margin = 0.55 / (3.2 * rows)  # about half an inch, whatever the number of rows
    fig.subplots_adjust(left=0.07, right=0.98, bottom=margin, top=1 - 1.5 * margin,
                        hspace=0.55, wspace=0.22)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=80, metadata={"Software": None})
    plt.close(fig)
