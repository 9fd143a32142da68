"""The CycleGAN baseline: networks, training, resume, determinism, the reporting protocols and
every output, on tiny data (in memory, and in a release read through ReleaseDataset)."""

import csv
import hashlib
import json
import logging

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
import yaml
from helpers import ROOT as PROJECT_ROOT
from torch.utils.data import Dataset

from mmid.baseline import baseline_options, run_baseline, run_baseline_on
from mmid.baseline.data import MODALITIES, fit_scaling, load_split, release_source, to_chw
from mmid.baseline.model import CycleGAN, ImagePool, NLayerDiscriminator, ResnetGenerator
from mmid.baseline.protocol import PAPER_RUN, PAPER_TRAINING, reductions
from mmid.cli import main as mmid_main
from mmid.dataset import SampleKey
from mmid.errors import ConfigError, ReleaseError, ReleaseSelectionError

W, H = 32, 24
SPLITS = {"train": ["rec_a", "rec_b"], "val": ["rec_c"], "test": ["rec_d"]}
TINY = {"width": W, "height": H, "ngf": 4, "ndf": 4, "n_blocks": 1, "batch_size": 2,
        "epochs": 1, "cameras": ["davis"], "threads": 1, "train_every": 1}


def make_sample(rec_no: int, k: int, w: int = 40, h: int = 30, bins: int = 3) -> dict:
    """A sample whose inputs all carry the depth's structure (a ramp and a box)."""
    rng = np.random.default_rng([rec_no, k])
    yy, xx = np.mgrid[0:h, 0:w]
    depth = (1.0 + 4.0 * xx / w).astype(np.float32)
    x0 = int(rng.integers(5, w - 15))
    depth[8:20, x0:x0 + 10] = 0.8
    depth[rng.random((h, w)) < 0.05] = 0.0
    edge = (np.abs(np.diff(depth, axis=1, prepend=depth[:, :1])) > 0.1)
    grey = (255 * np.clip(depth / 5, 0, 1)).astype(np.uint8)
    return {
        "depth": depth,
        "rgb": np.repeat(grey[..., None], 3, axis=2),
        "acc": np.where(edge, np.where(xx % 2 == 0, 1, -1), 0).astype(np.int8),
        "behi": edge.astype(np.uint8),
        "sae": np.where(edge, rng.random((h, w)), 0).astype(np.float32),
        "tencode": np.stack([edge * 255, edge * (xx * 4 % 256), edge * 0], -1).astype(np.uint8),
        "eros": (edge * 255).astype(np.uint8),
        "voxel": np.stack([edge * (b - 1.0) * 2 for b in range(bins)]).astype(np.float32),
    }


class Memory(Dataset):
    """ReleaseDataset's items for one camera, input and depth, made in memory."""

    def __init__(self, recs, camera, modality, per_rec=2, make=make_sample):
        self.keys = [SampleKey(r, k, 1000 * k) for r in recs for k in range(per_rec)]
        self.camera, self.modality, self.make = camera, modality, make

    def __len__(self):
        return len(self.keys)

    def __getitem__(self, i):
        rec, k, t = self.keys[i]
        s = self.make(ord(rec[-1]), k)
        return {"recording": rec, "sample": k, "t_ref_us": t,
                self.camera: {self.modality: torch.from_numpy(s[self.modality]),
                              "depth": torch.from_numpy(s["depth"])}}


def provider(per_rec: int = 2, splits=SPLITS):
    def source(split, camera, modality):
        return Memory(splits[split], camera, modality, per_rec)
    return source


def sums(folder):
    return (folder / "SHA256SUMS").read_text()


# --- networks -----------------------------------------------------------------------------

def test_generator_maps_channels_and_keeps_size():
    g = ResnetGenerator(5, 1, ngf=4, n_blocks=2)
    with torch.no_grad():
        y = g(torch.randn(2, 5, H, W))
    assert y.shape == (2, 1, H, W)
    assert float(y.abs().max()) <= 1.0


def receptive_field(net) -> int:
    # Instance norm couples every pixel, so the patch size is read off the convolutions.
    rf, jump = 1, 1
    for m in net.modules():
        if isinstance(m, torch.nn.Conv2d):
            rf += (m.kernel_size[0] - 1) * jump
            jump *= m.stride[0]
    return rf


def test_patchgan_with_three_layers_sees_70x70_patches():
    assert receptive_field(NLayerDiscriminator(1, ndf=2, n_layers=3)) == 70
    assert receptive_field(NLayerDiscriminator(1, ndf=2, n_layers=1)) == 16
    out = NLayerDiscriminator(3, ndf=2)(torch.zeros(1, 3, H, W))
    assert out.shape[:2] == (1, 1) and out.numel() > 1  # a map of patch verdicts


def test_image_pool_fills_then_mixes_history_and_new():
    pool = ImagePool(3, seed=0)
    first = torch.arange(3.0).view(3, 1, 1, 1)
    assert torch.equal(pool.query(first), first)  # filling: returned as is
    new = torch.full((20, 1, 1, 1), 9.0)
    out = pool.query(new).flatten().tolist()
    assert set(out) <= {0.0, 1.0, 2.0, 9.0}
    assert 9.0 in out and set(out) & {0.0, 1.0, 2.0}
    assert ImagePool(0, seed=0).query(new) is new


@pytest.mark.parametrize(("channels", "mismatch", "identity"),
                         [(1, "skip", True), (3, "map", True), (3, "skip", False)])
def test_identity_term_for_channel_counts(channels, mismatch, identity):
    opts = {**baseline_options(TINY), "identity_mismatch": mismatch}
    model = CycleGAN(channels, opts, torch.device("cpu"), seed=0)
    assert model.use_identity is identity
    gen = torch.Generator().manual_seed(0)
    losses = model.train_step(torch.rand(2, channels, H, W, generator=gen) * 2 - 1,
                              torch.rand(2, 1, H, W, generator=gen) * 2 - 1)
    assert (losses["identity"] > 0) is identity
    assert set(losses) >= {"g_total", "cycle", "d_z", "d_h"}


def test_scalings_follow_the_release_ranges():
    s = make_sample(1, 0)
    assert fit_scaling("rgb", []).apply(np.array([0.0, 255.0])).tolist() == [-1.0, 1.0]
    assert fit_scaling("acc", []).apply(np.array([-1.0, 0.0, 1.0])).tolist() == [-1, 0, 1]
    vox = to_chw("voxel", s["voxel"], "here")
    scaled = fit_scaling("voxel", [vox]).apply(vox)
    assert float(np.abs(scaled).max()) == 1.0 and np.array_equal(scaled == 0, vox == 0)
    for m in MODALITIES:
        assert to_chw(m, s[m], "here").ndim == 3


# --- the whole baseline --------------------------------------------------------------------

def test_every_modality_trains_and_every_output_is_written(tmp_path):
    out = tmp_path / "baseline"
    res = run_baseline_on(provider(), out, {**TINY, "work_dir": str(tmp_path / "work")})
    names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert names == {"metrics.csv", "tables.md", "training.csv", "baseline.json", "SHA256SUMS",
                     "figures/qualitative_davis.png", "figures/losses_davis.png"}
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert {(r["modality"], r["recording"]) for r in rows} == {
        (m, rec) for m in MODALITIES for rec in ("rec_d", "all")}
    assert all(r["reported_epoch"] == "1" and r["samples"] == "2" for r in rows)
    assert {(r["protocol"], r["split"], r["epochs"], r["seed"]) for r in rows} == {
        ("best_on_val", "test", "1", "0")}
    for r in rows:
        assert 0 <= float(r["rmse"]) <= 1 and 0 <= float(r["delta1"]) <= 1
    assert len(res["metrics"]) == len(rows)
    # SHA256SUMS lists every other file with its digest
    listed = {}
    for line in sums(out).splitlines():
        digest, rel = line.split("  ")
        listed[rel] = digest
    assert set(listed) == names - {"SHA256SUMS"}
    for rel, digest in listed.items():
        assert hashlib.sha256((out / rel).read_bytes()).hexdigest() == digest
    tables = (out / "tables.md").read_text()
    assert "0.2675" in tables and "8.564" in tables  # published SAE RMSE, E2Depth RMSE
    assert "published numbers of the dataset paper on the real dataset" in tables
    assert "Voxel grid" in tables and "Avg err 2 m" in tables
    png = (out / "figures" / "losses_davis.png").read_bytes()
    assert png.startswith(b"\x89PNG") and b"Software" not in png
    assert (tmp_path / "work" / "davis" / "voxel" / "last.pt").exists()


def test_same_seed_same_bytes_other_seed_other_numbers(tmp_path):
    opts = {**TINY, "modalities": ["sae"], "epochs": 2}
    for run in ("a", "b"):
        run_baseline_on(provider(), tmp_path / run, {**opts, "work_dir": str(tmp_path / f"w{run}")})
    assert sums(tmp_path / "a") == sums(tmp_path / "b")
    run_baseline_on(provider(), tmp_path / "c", {**opts, "seed": 1, "work_dir": str(tmp_path / "wc")})
    assert (tmp_path / "a" / "metrics.csv").read_text() != (tmp_path / "c" / "metrics.csv").read_text()


def test_interrupted_training_resumes_to_the_same_result(tmp_path, caplog, monkeypatch):
    opts = {**TINY, "modalities": ["tencode"], "epochs": 3}
    run_baseline_on(provider(), tmp_path / "straight", {**opts, "work_dir": str(tmp_path / "w1")})
    # A crash in the middle of epoch 2 (2 steps per epoch: the 4th step dies) ...
    work = str(tmp_path / "w2")
    real_step, calls = CycleGAN.train_step, []

    def dying_step(self, h, z):
        calls.append(1)
        if len(calls) == 4:
            raise RuntimeError("killed")
        return real_step(self, h, z)

    monkeypatch.setattr(CycleGAN, "train_step", dying_step)
    with pytest.raises(RuntimeError, match="killed"):
        run_baseline_on(provider(), tmp_path / "resumed", {**opts, "work_dir": work})
    assert not (tmp_path / "resumed").exists()  # nothing half-written
    monkeypatch.setattr(CycleGAN, "train_step", real_step)
    # ... and the restarted run carries on after epoch 1, to the same bytes.
    with caplog.at_level(logging.INFO, logger="mmid.baseline.train"):
        run_baseline_on(provider(), tmp_path / "resumed", {**opts, "work_dir": work})
    assert "resuming after epoch 1" in caplog.text
    assert sums(tmp_path / "straight") == sums(tmp_path / "resumed")
    history = list(csv.DictReader((tmp_path / "resumed" / "training.csv").open()))
    assert [r["epoch"] for r in history] == ["1", "2", "3"]


def test_more_epochs_continue_a_finished_model(tmp_path, caplog):
    opts = {**TINY, "modalities": ["acc"], "work_dir": str(tmp_path / "w")}
    run_baseline_on(provider(), tmp_path / "a", opts)
    with caplog.at_level(logging.INFO, logger="mmid.baseline.train"):
        run_baseline_on(provider(), tmp_path / "b", {**opts, "epochs": 2})
    assert "resuming after epoch 1" in caplog.text
    assert "acc epoch 1/2" not in caplog.text and "acc epoch 2/2" in caplog.text


def test_a_checkpoint_past_the_final_epoch_is_not_reported(tmp_path, caplog):
    opts = {**TINY, "modalities": ["behi"], "protocol": "paper"}
    run_baseline_on(provider(), tmp_path / "two", {**opts, "epochs": 2,
                                                   "work_dir": str(tmp_path / "w")})
    with caplog.at_level(logging.INFO, logger="mmid.baseline.train"):
        run_baseline_on(provider(), tmp_path / "one", {**opts, "work_dir": str(tmp_path / "w")})
    assert "is past epoch 1; training afresh" in caplog.text
    run_baseline_on(provider(), tmp_path / "fresh", {**opts, "work_dir": str(tmp_path / "w1")})
    assert sums(tmp_path / "one") == sums(tmp_path / "fresh")


def test_checkpoint_of_other_options_is_not_resumed(tmp_path, caplog):
    opts = {**TINY, "modalities": ["behi"], "work_dir": str(tmp_path / "w")}
    run_baseline_on(provider(), tmp_path / "a", opts)
    with caplog.at_level(logging.INFO, logger="mmid.baseline.train"):
        run_baseline_on(provider(), tmp_path / "b", {**opts, "ngf": 2})
    assert "training afresh" in caplog.text


def test_empty_reported_split_and_bad_shapes_raise_naming_the_place(tmp_path):
    no_test = provider(splits={**SPLITS, "test": []})
    with pytest.raises(ReleaseError, match="test split has no samples of camera davis"):
        run_baseline_on(no_test, tmp_path / "x", {**TINY, "modalities": ["acc"]})
    no_val = provider(splits={**SPLITS, "val": []})
    with pytest.raises(ReleaseError, match="val split has no samples of camera davis, "
                                           "modality acc .protocol paper reports on val"):
        run_baseline_on(no_val, tmp_path / "x", {**TINY, "modalities": ["acc"],
                                                 "protocol": "paper"})

    def bad(split, camera, modality):
        return Memory(["rec_z"], camera, modality, per_rec=1, make=lambda r, k: {
            "voxel": np.zeros((3, 4, 5, 6), np.float32), "depth": np.zeros((4, 5), np.float32)})
    with pytest.raises(ReleaseError, match="recording rec_z, sample 0: voxel has shape"):
        run_baseline_on(bad, tmp_path / "y", {**TINY, "modalities": ["voxel"]})
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_paper_protocol_reports_the_final_epoch_on_val(tmp_path):
    opts = {**TINY, "modalities": ["sae"], "epochs": 3, "select_metric": "delta1"}
    best = run_baseline_on(provider(), tmp_path / "best", {**opts, "work_dir": str(tmp_path / "w")})
    paper = run_baseline_on(provider(), tmp_path / "paper",
                            {**opts, "protocol": "paper", "work_dir": str(tmp_path / "w")})
    # the same checkpoints (training does not depend on the protocol), reported two ways
    rows = {r["recording"]: r for r in csv.DictReader((tmp_path / "paper" / "metrics.csv").open())}
    assert set(rows) == {"rec_c", "all"}  # the val recording
    assert {(r["protocol"], r["split"], r["reported_epoch"], r["epochs"]) for r in
            rows.values()} == {("paper", "val", "3", "3")}
    history = list(csv.DictReader((tmp_path / "paper" / "training.csv").open()))
    assert float(history[-1]["val_delta1"]) == pytest.approx(float(rows["all"]["delta1"]),
                                                             abs=1e-6)
    assert best["models"]["davis/sae"]["best_epoch_on_val"] == \
        paper["models"]["davis/sae"]["best_epoch_on_val"]
    tables = (tmp_path / "paper" / "tables.md").read_text()
    assert "Protocol **paper**: the final epoch's generator, reported on the **val** split " \
           "(rec_c); 3 epoch(s), seed 0; **reduced**" in tables
    assert "epochs 3 (paper 100)" in tables and "batch_size 2 (paper 8)" in tables
    # every results table states the protocol, the split, the epochs and the seed
    assert tables.count("Protocol paper, val split, 3 epoch(s), seed 0.") == 3
    assert json.loads((tmp_path / "paper" / "baseline.json").read_text())["protocol"] == "paper"
    best_tables = (tmp_path / "best" / "tables.md").read_text()
    assert "Protocol **best_on_val**: the epoch chosen on val by delta1, reported on the " \
           "**test** split (rec_d)" in best_tables
    assert best_tables.count("Protocol best_on_val, test split, 3 epoch(s), seed 0.") == 3


def test_full_configuration_carries_the_papers_protocol():
    full = yaml.safe_load((PROJECT_ROOT / "config" / "baseline_full.yaml").read_text())
    o = baseline_options(full["baseline"])
    assert (o["epochs"], o["batch_size"], o["lr_g"], o["lr_d"], o["beta1"], o["beta2"]) == (
        100, 8, 2e-4, 2e-4, 0.5, 0.999)
    assert PAPER_TRAINING == {"epochs": 100, "batch_size": 8, "lr_g": 2e-4, "lr_d": 2e-4,
                              "beta1": 0.5, "beta2": 0.999}
    assert (o["ngf"], o["ndf"], o["n_blocks"], o["n_layers_d"], o["pool_size"]) == (
        64, 64, 9, 3, 50)
    assert (o["lambda_cyc"], o["lambda_id"], o["train_every"]) == (10.0, 0.5, 1)
    assert o["protocol"] == "paper" and reductions(o) == []
    # the shipped defaults are a reduced run, and say how
    default = baseline_options({})
    assert default["protocol"] == "best_on_val"
    assert {r.split()[0] for r in reductions(default)} == {
        k for k in {**PAPER_TRAINING, **PAPER_RUN} if default[k] != {**PAPER_TRAINING,
                                                                      **PAPER_RUN}[k]}
    assert "epochs 3 (paper 100)" in reductions(default)


def test_bad_options_raise_config_error():
    with pytest.raises(ConfigError, match="width"):
        baseline_options({"width": 30})
    with pytest.raises(ConfigError, match="modalities"):
        baseline_options({"modalities": ["depth"]})
    with pytest.raises(ConfigError, match="protocol"):
        baseline_options({"protocol": "epoch_100"})


# --- on a release folder, through mmid.dataset.ReleaseDataset ------------------------------

def write_release(root, per_rec=2):
    """A minimal release in the layout that ReleaseDataset reads, SHA256SUMS included."""
    (root / "splits").mkdir(parents=True)
    for split, recs in SPLITS.items():
        (root / "splits" / f"{split}.txt").write_text("".join(f"{r}\n" for r in recs))
        for rec in recs:
            sd = root / "recordings" / rec / "samples"
            (sd / "davis").mkdir(parents=True)
            for k in range(per_rec):
                s = make_sample(ord(rec[-1]), k)
                np.savez(sd / "davis" / f"{k:06d}.npz", **s)
            members = {m: {"dtype": str(v.dtype), "shape": list(v.shape)} for m, v in s.items()}
            (sd / "davis.json").write_text(json.dumps({"members": members}))
            pq.write_table(pa.table({"sample": np.arange(per_rec, dtype=np.int64),
                                     "t_ref": 1000 * np.arange(per_rec, dtype=np.int64)}),
                           sd / "davis.parquet")
    files = sorted(p for p in root.rglob("*") if p.is_file())
    (root / "SHA256SUMS").write_text("".join(
        f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.relative_to(root).as_posix()}\n"
        for p in files))


def test_run_baseline_on_a_release_and_through_the_cli(tmp_path, capsys):
    rel = tmp_path / "release" / "0.1.0"
    write_release(rel)
    opts = {**TINY, "modalities": ["eros"], "cameras": None, "work_dir": str(tmp_path / "w")}
    res = run_baseline(rel, rel / "baseline", opts)
    assert res["models"]["davis/eros"]["samples"] == {"train": 4, "val": 2, "test": 2}
    res = run_baseline(rel, tmp_path / "every2",
                       {**opts, "train_every": 2, "work_dir": str(tmp_path / "w2")})
    assert res["models"]["davis/eros"]["samples"] == {"train": 2, "val": 2, "test": 2}
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("baseline:\n  modalities: [eros]\n  width: 32\n  height: 24\n  ngf: 4\n"
                   "  ndf: 4\n  n_blocks: 1\n  epochs: 1\n  batch_size: 2\n  threads: 1\n  train_every: 1\n"
                   f"  work_dir: {tmp_path / 'w'}\n")
    assert mmid_main(["baseline", str(rel), str(tmp_path / "cli_out"), "--config", str(cfg)]) == 0
    assert sums(tmp_path / "cli_out") == sums(rel / "baseline")
    assert "davis/eros (best_on_val: test split, epoch 1 of 1, seed 0)" in capsys.readouterr().out


def test_the_reduced_paper_protocol_on_a_release_on_the_cpu(tmp_path):
    """What CI checks of the paper protocol where no GPU is lent: its reporting, at a size
    a CPU trains in seconds (the tables call it reduced)."""
    rel = tmp_path / "release"
    write_release(rel)
    out = tmp_path / "paper"
    res = run_baseline(rel, out, {**TINY, "modalities": ["behi"], "protocol": "paper",
                                  "epochs": 2, "device": "cpu", "work_dir": str(tmp_path / "w")})
    assert res["device"] == "cpu"
    assert res["models"]["davis/behi"]["samples"] == {"train": 4, "val": 2}  # test not read
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert {(r["recording"], r["split"], r["reported_epoch"]) for r in rows} == {
        ("rec_c", "val", "2"), ("all", "val", "2")}
    tables = (out / "tables.md").read_text()
    assert "**reduced**" in tables and "device cpu" in tables


def test_load_split_gives_the_same_tensors_with_workers(tmp_path):
    rel = tmp_path / "release"
    write_release(rel, per_rec=3)
    source = release_source(rel)
    splits = [load_split(source("train", "davis", "tencode"), "train", "davis", "tencode",
                         W, H, every=2, workers=n) for n in (0, 2)]
    assert splits[0].recordings == splits[1].recordings == ["rec_a"] * 2 + ["rec_b"] * 2
    for a, b in zip(splits[0].inputs, splits[1].inputs, strict=True):
        assert a.tobytes() == b.tobytes() and a.shape == (3, H, W)
    assert splits[0].depth.tobytes() == splits[1].depth.tobytes()


def test_a_release_the_dataset_refuses_stops_the_baseline(tmp_path):
    rel = tmp_path / "release"
    write_release(rel)
    with pytest.raises(ReleaseSelectionError, match="no camera 'evk4'"):
        run_baseline(rel, tmp_path / "x", {**TINY, "cameras": ["evk4"], "modalities": ["acc"],
                                           "work_dir": str(tmp_path / "w")})
    sample = rel / "recordings" / "rec_c" / "samples" / "davis" / "000001.npz"
    data = bytearray(sample.read_bytes())
    data[-30] ^= 0xFF
    sample.write_bytes(bytes(data))
    with pytest.raises(ReleaseError, match="recordings/rec_c/samples/davis/000001.npz"):
        run_baseline(rel, tmp_path / "x", {**TINY, "modalities": ["acc"],
                                           "work_dir": str(tmp_path / "w")})
    assert not (tmp_path / "x").exists()
