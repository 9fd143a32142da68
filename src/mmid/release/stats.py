"""The release's summary (the dataset paper's Table II), from its own files.json listings and
event/frame timestamps, broken down by split, environment, lighting and activity (the sheet's
columns)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.config import is_synthetic
from mmid.formats import release_layout as layout
from mmid.formats.files import atomic_path, read_json
from mmid.formats.release_layout import SPLITS

TABLE_II = (("Rosbag sequences", "recordings"), ("D435i RGB images", "rgb_images"),
            ("D435i depth images", "depth_images"), ("DAVIS346 frames", "davis_frames"),
            ("DAVIS346 events", "davis_events"), ("EVK4 events", "evk4_events"),
            ("DAVIS346 IMU samples", "davis_imu_samples"),
            ("D435i IMU samples", "d435i_imu_samples"))


def _rows(files: dict, rel: str) -> int:
    e = files.get(rel)
    if e is None:
        return 0
    if "rows" in e:
        return int(e["rows"])
    return int(e["shape"][0])


def span_us(rec_dir: Path, files: dict) -> int:
    """The recording's length: first to last timestamp over its event cameras (their
    ``events/<cam>.json``) and frame streams (``frames/<stream>.parquet``), µs."""
    starts, ends = [], []
    for rel in files:
        parent, name = rel.rpartition("/")[0], rel.rpartition("/")[2]
        if parent == layout.EVENTS and name.endswith(".json"):
            desc = read_json(rec_dir / rel)
            if desc.get("count"):
                starts.append(int(desc["t0_us"]))
                ends.append(int(desc["t1_us"]))
        elif parent == layout.FRAMES and name.endswith(".parquet") and files[rel].get("rows"):
            t = pq.read_table(rec_dir / rel, columns=["t"]).column("t").to_numpy()
            starts.append(int(t.min()))
            ends.append(int(t.max()))
    return max(ends) - min(starts) if starts else 0


def _frames(files: dict, stream: str) -> int:
    """A stream's frame count: its decoded stack's, or its recorded table's rows."""
    return _rows(files, layout.frame_stack(stream)) or _rows(files,
                                                              layout.recorded_frames(stream))


def recording_stats(files: dict, rec_dir: Path) -> dict:
    """One recording's counts, from its files.json (``files``), and its length."""
    return {
        "duration_us": span_us(rec_dir, files),
        "rgb_images": _frames(files, "d435i_color"),
        "depth_images": _frames(files, "d435i_depth"),
        "davis_frames": _frames(files, "davis"),
        "davis_events": _rows(files, layout.event_table("davis")),
        "evk4_events": _rows(files, layout.event_table("evk4")),
        "davis_imu_samples": _rows(files, layout.imu_table("davis_imu")),
        "d435i_imu_samples": _rows(files, layout.imu_table("d435i_imu")),
        "davis_samples": _rows(files, layout.sample_table("davis")),
        "evk4_samples": _rows(files, layout.sample_table("evk4")),
        "bytes": sum(int(e["size"]) for e in files.values()),
    }


# What moves besides the rig, for a row whose sheet leaves ``activity`` empty: a synthetic
# recording is static (mmid.synth refuses to make one with people it cannot draw); of a real
# one the sheet says nothing.
UNSTATED = "not stated"


def row_activity(row: dict) -> str:
    """The recording's activity (static, people) as its sheet row gives it."""
    return row.get("activity") or ("static" if is_synthetic(row) else UNSTATED)


# The breakdowns of stats.json, each by one property of the sheet row.
BREAKDOWNS = (("by_environment", "environment", lambda row: row.get("environment") or ""),
              ("by_lighting", "lighting", lambda row: row.get("lighting") or ""),
              ("by_activity", "activity", row_activity))


def compute_stats(per_rec: dict[str, dict], splits: dict[str, str], rows: dict) -> dict:
    """Totals over the release, per split, environment, lighting and activity, and per
    recording."""
    keys = ["duration_us"] + [k for _, k in TABLE_II if k != "recordings"] + [
        "davis_samples", "evk4_samples", "bytes"]

    def total(recs: list[str]) -> dict:
        t = {"recordings": len(recs)}
        for k in keys:
            t[k] = sum(per_rec[r][k] for r in recs)
        return t

    recs = sorted(per_rec)
    out = {"total": total(recs),
           "by_split": {s: total([r for r in recs if splits[r] == s]) for s in SPLITS}}
    for name, _, of in BREAKDOWNS:
        values = {r: of(rows[r]) for r in recs}
        out[name] = {v: total([r for r in recs if values[r] == v])
                     for v in sorted(set(values.values()))}
    out["recordings"] = {r: per_rec[r] for r in recs}
    return out


def _human(n: int) -> str:
    for div, suf in ((1e9, "B"), (1e6, "M"), (1e3, "K")):
        if n >= div:
            return f"{n / div:.2f}{suf}"
    return str(n)


# The columns of a breakdown table: (header, stats key); durations in seconds.
BREAKDOWN_COLUMNS = (("recordings", "recordings"), ("duration (s)", "duration_us"),
                     ("RGB images", "rgb_images"), ("depth images", "depth_images"),
                     ("DAVIS346 frames", "davis_frames"), ("DAVIS346 events", "davis_events"),
                     ("EVK4 events", "evk4_events"))


def breakdown_tables(stats: dict) -> str:
    """Markdown tables of the counts by lighting and by activity (shared by stats.md and the
    dataset card)."""
    out = []
    for name, column, _ in BREAKDOWNS[1:]:
        out += [f"| {column} | " + " | ".join(h for h, _ in BREAKDOWN_COLUMNS) + " |",
                "|---|" + "---:|" * len(BREAKDOWN_COLUMNS)]
        for value, v in stats[name].items():
            cells = [f"{v[k] / 1e6:.1f}" if k == "duration_us" else str(v[k])
                     for _, k in BREAKDOWN_COLUMNS]
            out.append(f"| {value} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def stats_markdown(stats: dict, version: str) -> str:
    """stats.md: Table II, then the counts by split, environment, lighting and activity."""
    t = stats["total"]
    lines = [f"# Release {version}: dataset summary", "",
             "Computed from the release's own files (the dataset paper's Table II).", "",
             "| Data | Total | exact |", "|---|---:|---:|"]
    lines += [f"| {label} | {_human(t[k])} | {t[k]} |" for label, k in TABLE_II]
    lines += ["", "## By split", "", "| split | recordings | depth images | DAVIS events | "
              "EVK4 events | DAVIS samples | EVK4 samples |", "|---|---:|---:|---:|---:|---:|---:|"]
    for s, v in stats["by_split"].items():
        lines.append(f"| {s} | {v['recordings']} | {v['depth_images']} | {v['davis_events']} | "
                     f"{v['evk4_events']} | {v['davis_samples']} | {v['evk4_samples']} |")
    lines += ["", "## By environment", "", "| environment | recordings | depth images |",
              "|---|---:|---:|"]
    for e, v in stats["by_environment"].items():
        lines.append(f"| {e} | {v['recordings']} | {v['depth_images']} |")
    lines += ["", "## By lighting and activity", "",
              "Activity is the sheet's `activity` column (people moving in the scene, or "
              "static); a synthetic recording without it is static, a real one "
              f"`{UNSTATED}`.", "", breakdown_tables(stats).rstrip("\n")]
    return "\n".join(lines) + "\n"


def stats_figure(stats_json: Path, out_png: Path) -> None:
    """Per-recording events and depth frames: the report's release statistics figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = read_json(stats_json)["recordings"]
    names = sorted(recs)
    fig, axes = plt.subplots(1, 2, figsize=(10, 0.4 * len(names) + 1.5))
    y = np.arange(len(names))
    axes[0].barh(y - 0.2, [recs[n]["davis_events"] / 1e6 for n in names], 0.4, label="DAVIS")
    axes[0].barh(y + 0.2, [recs[n]["evk4_events"] / 1e6 for n in names], 0.4, label="EVK4")
    axes[0].set_xlabel("events (millions)")
    axes[0].legend()
    axes[1].barh(y, [recs[n]["depth_images"] for n in names])
    axes[1].set_xlabel("depth frames")
    for ax in axes:
        ax.set_yticks(y, names)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png", dpi=80)
    plt.close(fig)
