"""The baseline: a CycleGAN per input modality and event camera, from the release to the tables.

``run_baseline(release_dir, out_dir, options)`` reads the release through
``mmid.dataset.ReleaseDataset``, trains each model on its train split (checkpoints under
``options["work_dir"]``, resumed when a run is restarted), reports it as the ``protocol`` says
(:mod:`mmid.baseline.protocol`: ``paper``, the final epoch on val; ``best_on_val``, the epoch
chosen on val, on test) and writes ``out_dir`` in one atomic move:

- ``metrics.csv``: per camera, modality and recording of the reported split (plus an ``all``
  row per model), with the protocol, split, epochs, seed and reported epoch, and every metric
  of :mod:`mmid.baseline.metrics`;
- ``tables.md``: the dataset paper's Tables IV and V and the E2Depth metric set, with the
  published numbers beside ours, each table stating the protocol, split, epochs and seed;
- ``training.csv``: mean losses and the val metric per epoch;
- ``figures/qualitative_{camera}.png`` and ``figures/losses_{camera}.png``;
- ``baseline.json``: the options, protocol, device, reported epochs, input scalings, sample
  counts;
- ``SHA256SUMS``: every other file of the folder, relative paths (``sha256sum -c`` format).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import logging
import os
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
import yaml

from mmid.baseline.data import (
    Source,
    depth_tensor,
    fit_scaling,
    input_tensor,
    load_split,
    release_cameras,
    release_source,
)
from mmid.baseline.figures import loss_curves, qualitative_grid
from mmid.baseline.metrics import mean_metrics, metric_names
from mmid.baseline.protocol import protocol
from mmid.baseline.tables import metrics_csv, tables_md
from mmid.baseline.train import LOSS_NAMES, evaluate, predict_depth, train_model
from mmid.errors import ConfigError, ReleaseError
from mmid.formats.files import atomic_path, dumps_json

__all__ = ["baseline_options", "config_section", "run_baseline_rule", "run_baseline", "run_baseline_on"]

log = logging.getLogger(__name__)

DEFAULT_CAMERAS = ["davis", "evk4"]


def run_baseline_rule(release_dir: Path, out_dir: Path, section: dict, cameras: list[str],
                      work_dir: Path) -> dict:
    """The baseline rule: :func:`run_baseline` with the config section, the cameras it trains on
    and its scratch folder (the section's ``work_dir``, else ``work_dir``)."""
    options = {**section, "cameras": cameras, "work_dir": section["work_dir"] or str(work_dir)}
    return run_baseline(Path(release_dir), Path(out_dir), options)


def baseline_options(section: dict | None = None) -> dict:
    """The ``baseline`` config section validated against its schema, defaults filled in."""
    from mmid.config import section_schema, validate

    schema = section_schema("baseline")
    return validate(section or {}, schema, "config baseline")


def resolve_device(choice: str) -> torch.device:
    if choice == "cuda" and not torch.cuda.is_available():
        raise ConfigError("config baseline.device: cuda requested but no CUDA device is present")
    if choice == "cpu" or (choice == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    return torch.device("cuda")


@contextlib.contextmanager
def deterministic_torch(threads: int, device: torch.device) -> Iterator[None]:
    """Deterministic kernels and a fixed thread count for the run, restored afterwards."""
    prev = (torch.are_deterministic_algorithms_enabled(), torch.get_num_threads())
    # cuBLAS needs this workspace setting to be deterministic; it must precede CUDA's start.
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    # CUDA has no deterministic reflection-pad backward: there it warns instead of failing,
    # so GPU runs are repeatable only up to that kernel.
    torch.use_deterministic_algorithms(True, warn_only=device.type == "cuda")
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(prev[0])
        torch.set_num_threads(prev[1])


def _model_seed(seed: int, camera: str, modality: str) -> int:
    # Each model its own stream, stable across runs and independent of which others are trained.
    return (seed * 1_000_003 + zlib.crc32(f"{camera}/{modality}".encode())) % (2 ** 31)


def _sha256sums(folder: Path) -> str:
    lines = []
    for p in sorted(q for q in folder.rglob("*") if q.is_file()):
        rel = p.relative_to(folder).as_posix()
        if rel != "SHA256SUMS":
            lines.append(f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {rel}")
    return "\n".join(lines) + "\n"


def _training_csv(histories: dict, metric: str) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["camera", "modality", "epoch", *LOSS_NAMES, f"val_{metric}"])
    for (cam, mod), hist in histories.items():
        for h in hist:
            w.writerow([cam, mod, h["epoch"], *(f"{h[k]:.6g}" for k in LOSS_NAMES),
                        f"{h[f'val_{metric}']:.6g}"])
    return buf.getvalue()


def _device_name(device: torch.device) -> str:
    """The device as the tables name it: ``cpu``, or ``cuda (<the GPU's name>)``."""
    return f"cuda ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else "cpu"


def run_baseline_on(source: Source, out_dir: Path, options: dict,
                    data: str = "the release") -> dict:
    """:func:`run_baseline` on any source of datasets (see :mod:`mmid.baseline.data`)."""
    opts = baseline_options(options)
    cameras = opts["cameras"] or DEFAULT_CAMERAS
    modalities = opts["modalities"]
    proto = protocol(opts)
    needed = ("train", "val") if proto.split == "val" else ("train", "val", "test")
    work_dir = Path(opts["work_dir"] or "work/baseline")
    device = resolve_device(opts["device"])
    w, h_px, d_max, batch = opts["width"], opts["height"], opts["d_max"], opts["batch_size"]
    names = metric_names(opts["cutoffs"])
    run = {"protocol": proto.name, "split": proto.split, "epochs": opts["epochs"],
           "seed": opts["seed"]}
    rows: list[dict] = []
    summary: dict = {}
    histories: dict = {}
    examples: dict[str, list] = {c: [] for c in cameras}
    models: dict = {}
    reported_recs: set[str] = set()
    with deterministic_torch(opts["threads"], device):
        for cam in cameras:
            for mod in modalities:
                label = f"{cam}/{mod}"
                splits = {s: load_split(source(s, cam, mod), s, cam, mod, w, h_px,
                                        opts["train_every"] if s == "train" else 1,
                                        opts["workers"])
                          for s in needed}
                for s in ("train", proto.split):
                    if not len(splits[s]):
                        raise ReleaseError(f"{data}: the {s} split has no samples of camera "
                                           f"{cam}, modality {mod} (protocol {proto.name} "
                                           f"reports on {proto.split})")
                c = splits["train"].channels
                for s in needed[1:]:
                    if len(splits[s]) and splits[s].channels != c:
                        raise ReleaseError(f"{data}: {label} has {splits[s].channels} channels "
                                           f"in the {s} split, {c} in train")
                scaling = fit_scaling(mod, splits["train"].inputs)
                tr, va, rep = splits["train"], splits["val"], splits[proto.split]
                val_h = (input_tensor(va, scaling) if len(va)
                         else torch.zeros((0, c, h_px, w)))
                train_h, train_z = input_tensor(tr, scaling), depth_tensor(tr.depth, d_max)
                counts = {s: len(splits[s]) for s in needed}
                del tr, splits  # the tensors are the copy training needs; halve peak memory
                log.info("%s: %s samples, %d channel(s), on %s; protocol %s", label,
                         ", ".join(f"{n} {s}" for s, n in counts.items()), c, device,
                         proto.name)
                trained = train_model(label, train_h, train_z, val_h, va.depth, opts,
                                      work_dir / cam / mod, device,
                                      _model_seed(opts["seed"], cam, mod), final=proto.final)
                pred = (predict_depth(trained.model, val_h, d_max, batch) if rep is va
                        else predict_depth(trained.model, input_tensor(rep, scaling), d_max,
                                           batch))
                per_sample = evaluate(pred, rep.depth, opts)
                base = {"camera": cam, "modality": mod, **run,
                        "reported_epoch": trained.reported_epoch}
                for rec in sorted(set(rep.recordings)):
                    sel = [m for m, r in zip(per_sample, rep.recordings, strict=True) if r == rec]
                    rows.append({**base, "recording": rec, "samples": len(sel),
                                 **mean_metrics(sel, names)})
                    reported_recs.add(rec)
                summary[(cam, mod)] = {**mean_metrics(per_sample, names),
                                       "reported_epoch": trained.reported_epoch}
                rows.append({**base, "recording": "all", "samples": len(per_sample),
                             **summary[(cam, mod)]})
                histories[(cam, mod)] = trained.history
                examples[cam].append((mod, rep.inputs[0], pred[0], rep.depth[0]))
                models[label] = {"reported_epoch": trained.reported_epoch,
                                 "best_epoch_on_val": trained.best_epoch,
                                 f"val_{opts['select_metric']}": trained.best_value,
                                 "channels": c, "scaling": scaling.as_dict(),
                                 "identity": "on" if trained.model.use_identity else "off",
                                 "samples": counts}
                log.info("%s on %s: rmse %.4f, ssim %.4f, delta1 %.3f, abs_rel %.3f", label,
                         proto.split, summary[(cam, mod)]["rmse"], summary[(cam, mod)]["ssim"],
                         summary[(cam, mod)]["delta1"], summary[(cam, mod)]["abs_rel"])

    no_val = [k for k, v in models.items() if v["samples"]["val"] == 0]
    info = {"data": data, "device": _device_name(device),
            "recordings": ", ".join(sorted(reported_recs)),
            "selection": "val split empty for " + ", ".join(no_val) + ": last epoch"
            if no_val else "lowest" if opts["select_metric"] in
            ("rmse", "mse", "mae", "abs_rel", "si_log", "rmse_m") else "highest"}
    recorded = {k: v for k, v in opts.items() if k not in ("work_dir", "workers")}
    with atomic_path(Path(out_dir)) as tmp:
        (tmp / "figures").mkdir(parents=True)
        (tmp / "metrics.csv").write_text(metrics_csv(rows, names))
        (tmp / "tables.md").write_text(tables_md(summary, cameras, modalities, opts, info))
        (tmp / "training.csv").write_text(_training_csv(histories, opts["select_metric"]))
        (tmp / "baseline.json").write_text(_json_safe(
            {"options": {**recorded, "cameras": cameras}, **run, "device": info["device"],
             "torch": torch.__version__, "models": models}))
        for cam in cameras:
            qualitative_grid(tmp / "figures" / f"qualitative_{cam}.png", cam, examples[cam],
                             d_max, proto.split)
            loss_curves(tmp / "figures" / f"losses_{cam}.png", cam,
                        {m: histories[(cam, m)] for m in modalities}, opts["select_metric"])
        (tmp / "SHA256SUMS").write_text(_sha256sums(tmp))
    log.info("baseline written to %s", out_dir)
    return {"out_dir": str(out_dir), "metrics": rows, "models": models, "device": device.type}


def _json_safe(obj: dict) -> str:
    """Deterministic JSON with undefined numbers (NaN) written as null."""
    def clean(o: object) -> object:
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, list | tuple):
            return [clean(v) for v in o]
        if isinstance(o, float) and not np.isfinite(o):
            return None
        return o
    return dumps_json(clean(obj))


def run_baseline(release_dir: Path, out_dir: Path, options: dict) -> dict:
    """Train, choose and evaluate every model on a release; write ``out_dir`` (see above)."""
    release_dir = Path(release_dir)
    if not release_dir.is_dir():
        raise ReleaseError(f"{release_dir}: no release folder")
    options = dict(options or {})
    if not options.get("cameras"):
        options["cameras"] = release_cameras(release_dir)
        if not options["cameras"]:
            raise ReleaseError(f"{release_dir}: no event camera has samples in every recording")
    return run_baseline_on(release_source(release_dir), Path(out_dir), options,
                           data=f"release {release_dir.name}")


def config_section(path: str | Path | None) -> dict:
    """The baseline settings of a YAML file: a whole config.yaml (its baseline section, its
    cameras) or the section alone; ``{}`` without a file."""
    section: dict = {}
    if path:
        try:
            raw = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"{path}: cannot read: {exc}") from exc
        if not isinstance(raw, dict):
            raise ConfigError(f"{path}: the config must be a mapping")
        # A whole config.yaml (its baseline section, its cameras) or the section alone.
        whole = "baseline" in raw or "version" in raw or "sequences" in raw
        section = dict(raw.get("baseline") or {}) if whole else raw
        if whole and raw.get("cameras") and not section.get("cameras"):
            section["cameras"] = raw["cameras"]
    return section
