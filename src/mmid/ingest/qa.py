"""QA figure of an ingest: event rate over time per camera, from the time index."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mmid.formats.files import atomic_path
from mmid.formats.ingest_layout import IngestLayout


def event_rates(ingest_dir: Path, bins: int = 500) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """camera -> (time s since its first event, events/s), from events/{camera}.index.npy."""
    out = {}
    for meta_path in sorted(IngestLayout(ingest_dir).events_dir.glob("*.json")):
        meta = json.loads(meta_path.read_text())
        cam = meta_path.stem
        if not meta["count"]:
            continue
        index = np.load(meta_path.with_suffix(".index.npy"))
        step = meta["index_step_us"]
        per_step = np.diff(index)
        group = max(1, int(np.ceil(len(per_step) / bins)))
        n = len(per_step) // group * group
        if n == 0:
            group, n = len(per_step), len(per_step)
        counts = per_step[:n].reshape(-1, group).sum(axis=1)
        t = (np.arange(len(counts)) + 0.5) * group * step / 1e6
        out[cam] = (t, counts / (group * step / 1e6))
    return out


def plot_event_rate(ingest_dir: Path, png: Path) -> None:
    """Write the event-rate figure (one line per camera) atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = event_rates(ingest_dir)
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=100)
    for cam, (t, r) in rates.items():
        ax.plot(t, r / 1e6, label=cam, linewidth=1.0)
    ax.set_xlabel("time since the camera's first event [s] (sensor clock)")
    ax.set_ylabel("event rate [Mev/s]")
    ax.set_title(f"event rate: {Path(ingest_dir).parent.name}")
    if rates:
        ax.legend(loc="upper right")
    else:
        ax.text(0.5, 0.5, "no events", ha="center", va="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(png) as tmp:
        # metadata pinned so the same ingest gives the same bytes
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
