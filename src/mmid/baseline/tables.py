"""metrics.csv and tables.md: our numbers in the papers' layouts, the published ones beside them.

The published values are copied from the papers' text (/work/shared/papers): the dataset
paper's Tables IV and V (CycleGAN on the real dataset, validation split, epoch 100) and the
optical-flow-compensation paper's Tables I and II (E2Depth and Mixed-EF2DNet on MVSEC).
"""

from __future__ import annotations

import csv
import io
import math

from mmid.baseline.metrics import cutoff_name
from mmid.baseline.protocol import protocol, reductions, statement

MODALITY_LABEL = {"rgb": "RGB Frame", "acc": "Acc. Events", "behi": "BEHI", "sae": "SAE",
                  "tencode": "Tencode", "eros": "EROS", "voxel": "Voxel grid"}

# Dataset paper, Table IV: MSE, RMSE, MAE, PSNR, SSIM (normalized depth).
PAPER_TABLE_IV = {
    "rgb": (0.1023, 0.2835, 0.2269, 11.89, 0.500),
    "acc": (0.0930, 0.2802, 0.2279, 11.73, 0.470),
    "behi": (0.0964, 0.2902, 0.2378, 11.27, 0.464),
    "sae": (0.0856, 0.2675, 0.2155, 12.14, 0.503),
    "tencode": (0.0894, 0.2779, 0.2217, 11.69, 0.485),
    "eros": (0.1052, 0.2974, 0.2457, 11.23, 0.501),
}
# Dataset paper, Table V: NCC, delta < 1.25, 1.25^2, 1.25^3.
PAPER_TABLE_V = {
    "rgb": (0.333, 0.260, 0.457, 0.608),
    "acc": (0.364, 0.254, 0.456, 0.607),
    "behi": (0.249, 0.228, 0.430, 0.594),
    "sae": (0.342, 0.255, 0.460, 0.606),
    "tencode": (0.312, 0.262, 0.463, 0.610),
    "eros": (0.298, 0.239, 0.427, 0.571),
}
# Optical-flow-compensation paper, Table II (MVSEC): Abs Rel, Sq Rel, RMSE, RMSE log, SI log,
# delta < 1.25, 1.25^2, 1.25^3.
PAPER_E2DEPTH = [
    ("E2Depth", "outdoor day1", (0.346, 0.516, 8.564, 0.421, 0.172, 0.567, 0.772, 0.876)),
    ("Mixed-EF2DNet", "outdoor day1", (0.319, 0.553, 8.333, 0.389, 0.144, 0.600, 0.799, 0.897)),
    ("E2Depth", "outdoor night1", (0.591, 2.121, 11.210, 0.646, 0.374, 0.408, 0.615, 0.754)),
    ("Mixed-EF2DNet", "outdoor night1",
     (0.428, 1.781, 8.869, 0.467, 0.204, 0.529, 0.725, 0.849)),
]
# Same paper, Table I (MVSEC): average absolute error (m) at cut-offs 10, 20, 30 m.
PAPER_AVG_ERROR = [
    ("E2Depth", "outdoor day1", (1.85, 2.64, 3.13)),
    ("Mixed-EF2DNet", "outdoor day1", (1.50, 2.39, 2.91)),
    ("E2Depth", "outdoor night1", (3.38, 3.82, 4.46)),
    ("Mixed-EF2DNet", "outdoor night1", (2.16, 2.91, 3.43)),
]

TABLE_IV_KEYS = ("mse", "rmse", "mae", "psnr", "ssim")
TABLE_V_KEYS = ("ncc", "delta1", "delta2", "delta3")
E2DEPTH_KEYS = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "si_log", "delta1", "delta2",
                "delta3")


def fmt(v: float, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "nan"
    return f"{v:.{digits}f}"


RUN_COLUMNS = ("protocol", "split", "epochs", "seed")


def metrics_csv(rows: list[dict], names: list[str]) -> str:
    """One row per camera, modality and recording of the reported split (and one ``all`` row
    per model), each with the protocol, split, epochs and seed it was made with."""
    buf = io.StringIO()
    head = ["camera", "modality", *RUN_COLUMNS, "reported_epoch", "recording", "samples"]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*head, *names])
    for r in rows:
        w.writerow([*(r[c] for c in head), *(fmt(r[n], 6) for n in names)])
    return buf.getvalue()


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _side_by_side(summary: dict, camera: str, modalities: list[str], keys: tuple[str, ...],
                  heads: tuple[str, ...], paper: dict, digits: tuple[int, ...]) -> list[str]:
    header = ["Modality", "Epoch"]
    for h in heads:
        header += [f"{h} (ours)", f"{h} (paper)"]
    rows = []
    for m in modalities:
        ours = summary[(camera, m)]
        row = [MODALITY_LABEL[m], str(ours["reported_epoch"])]
        for i, k in enumerate(keys):
            pub = paper.get(m)
            row += [fmt(ours[k], digits[i]), fmt(pub[i], digits[i]) if pub else "—"]
        rows.append(row)
    return _md_table(header, rows)


def tables_md(summary: dict, cameras: list[str], modalities: list[str], options: dict,
              info: dict) -> str:
    """The baseline's tables. ``summary[(camera, modality)]`` holds the reported split's means
    and ``reported_epoch``; ``info``: ``data``, ``recordings`` (of that split), ``device``,
    ``selection`` (how best_on_val chose)."""
    cut = options["cutoffs"]
    d_max = options["d_max"]
    proto = protocol(options)
    said = statement(options, info["recordings"])
    if proto.final:
        epoch = f"Each model is reported at its final epoch ({options['epochs']})"
    else:
        epoch = (f"Each model is reported at the epoch chosen on the val split by "
                 f"{options['select_metric']} ({info['selection']}; the Epoch column)")
    out = [
        "# Baseline: CycleGAN from event representation to depth",
        "",
        f"{said}",
        "",
    ]
    if reductions(options):
        out += ["The paper's run (its protocol, Table III's training and the reference's "
                "networks, config/baseline_full.yaml) is a GPU's job, one line: `mmid baseline "
                "<release> <out> --config config/baseline_full.yaml`.", ""]
    out += [
        f"Our numbers: {info['data']}, the **{proto.split}** split ({info['recordings']}). "
        f"{epoch}. Model: ResNet generators "
        f"({options['n_blocks']} blocks, ngf {options['ngf']}), 70x70-type PatchGAN "
        f"discriminators ({options['n_layers_d']} layers, ndf {options['ndf']}), LSGAN, "
        f"lambda_cyc {options['lambda_cyc']:g}, lambda_id {options['lambda_id']:g} "
        f"(identity mismatched channels: {options['identity_mismatch']}), "
        f"{options['width']}x{options['height']} pixels, batch {options['batch_size']}, "
        f"Adam lr G {options['lr_g']:g} / D {options['lr_d']:g}, betas "
        f"{options['beta1']:g} / {options['beta2']:g}, every {options['train_every']} train "
        f"sample(s), seed {options['seed']}, device {info['device']}.",
        "",
        "**The paper's columns are the published numbers of the dataset paper on the real "
        "dataset** (protocol paper: validation split, epoch 100, full-size model); they are "
        "there for the layout and the order of magnitude, not as a like-for-like comparison.",
        "",
        f"Normalization: depth clipped to [0, {d_max:g}] m and divided by {d_max:g}; only "
        "pixels with valid ground truth (> 0) count. PSNR with data range 1. SSIM: 7x7 uniform "
        "window, K1 0.01, K2 0.03, data range 1, averaged over valid pixels at least 3 pixels "
        "from the border. NCC: zero-mean normalized cross-correlation over valid pixels. "
        f"delta thresholds and the metric-set below: prediction clipped to "
        f"[{options['min_depth']:g}, {d_max:g}] m, pixels with ground truth in that range. "
        f"Each value is the mean over the {proto.split} split's samples (a per-recording "
        "breakdown is in metrics.csv).",
    ]
    caption = (f"Protocol {proto.name}, {proto.split} split, {options['epochs']} epoch(s), "
               f"seed {options['seed']}.")
    for cam in cameras:
        out += ["", f"## {cam}: pixel-wise and perceptual metrics (layout of the dataset paper's "
                    "Table IV)", "", caption, ""]
        out += _side_by_side(summary, cam, modalities, TABLE_IV_KEYS,
                             ("MSE ↓", "RMSE ↓", "MAE ↓", "PSNR ↑", "SSIM ↑"), PAPER_TABLE_IV,
                             (4, 4, 4, 2, 3))
        out += ["", f"## {cam}: geometric reliability (layout of the dataset paper's Table V)",
                "", caption, ""]
        out += _side_by_side(summary, cam, modalities, TABLE_V_KEYS,
                             ("NCC ↑", "δ<1.25 ↑", "δ<1.25² ↑", "δ<1.25³ ↑"), PAPER_TABLE_V,
                             (3, 3, 3, 3))
        out += ["", f"## {cam}: E2Depth metric set, metres (layout of the optical-flow-"
                    "compensation paper's Table II, with its Table I's average error at "
                    "cut-offs)", "", caption, ""]
        heads = ["Modality", "Epoch", "Abs Rel ↓", "Sq Rel ↓", "RMSE ↓", "RMSE log ↓",
                 "SI log ↓", "δ<1.25 ↑", "δ<1.25² ↑", "δ<1.25³ ↑",
                 *(f"Avg err {c:g} m ↓" for c in cut)]
        rows = []
        for m in modalities:
            s = summary[(cam, m)]
            rows.append([MODALITY_LABEL[m], str(s["reported_epoch"]),
                         *(fmt(s[k], 3) for k in E2DEPTH_KEYS),
                         *(fmt(s[cutoff_name(c)], 3) for c in cut)])
        out += _md_table(heads, rows)
    out += ["", "## Published E2Depth-set numbers (optical-flow-compensation paper, MVSEC "
                "outdoor driving, real data; cut-offs 10/20/30 m)", ""]
    heads = ["Method", "Sequence", "Abs Rel ↓", "Sq Rel ↓", "RMSE ↓", "RMSE log ↓", "SI log ↓",
             "δ<1.25 ↑", "δ<1.25² ↑", "δ<1.25³ ↑", "Avg err 10 m ↓", "Avg err 20 m ↓",
             "Avg err 30 m ↓"]
    rows = []
    for (meth, seq, vals), (_, _, avg) in zip(PAPER_E2DEPTH, PAPER_AVG_ERROR, strict=True):
        rows.append([meth, seq, *(f"{v:.3f}" for v in vals), *(f"{v:.2f}" for v in avg)])
    out += _md_table(heads, rows)
    return "\n".join(out) + "\n"
