"""mmid.dataset.ReleaseDataset: a release split as PyTorch tensors, worker-safe, deterministic,
and refusing bad input by name."""

from __future__ import annotations

import json
import pickle
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import ROOT
from torch.utils.data import DataLoader

from mmid.dataset import MODALITIES, ReleaseDataset, SampleKey, collate, open_release
from mmid.errors import (
    MissingDependency,
    ReleaseChecksumMismatch,
    ReleaseIncomplete,
    ReleaseSelectionError,
)
from mmid.formats.sample_layout import ALIGNED_DTYPES, DTYPES

CAMERAS = ["davis", "evk4"]


@pytest.fixture
def release(small_release):
    return small_release / "release"


def flat(obj, prefix=""):
    """Every tensor of an item or batch by its path, as (dtype, shape, bytes)."""
    if isinstance(obj, dict):
        return {k: v for key, val in obj.items() for k, v in flat(val, f"{prefix}/{key}").items()}
    if isinstance(obj, torch.Tensor):
        return {prefix: (obj.dtype, tuple(obj.shape), obj.numpy().tobytes())}
    return {prefix: obj}


def test_items_are_the_releases_arrays_as_tensors(release):
    ds = ReleaseDataset(release, "train", CAMERAS, list(MODALITIES))
    rel = open_release(release)
    t_ref = rel.sample_index("ra", "davis")["t_ref"]
    assert len(ds) == 3 and ds.keys[1] == SampleKey("ra", 1, int(t_ref[1]))
    for i, key in enumerate(ds.keys):
        item = ds[i]
        assert (item["recording"], item["sample"], item["t_ref_us"]) == key
        for cam in CAMERAS:
            assert list(item[cam]) == list(MODALITIES)
            want = rel.sample("ra", cam, key.sample)
            for m, arr in want.items():
                got = item[cam][m]
                assert got.dtype == torch.from_numpy(arr).dtype and got.numpy().tobytes() == \
                    arr.tobytes() and tuple(got.shape) == arr.shape
            window = json.loads((rel.recording_dir("ra") / f"samples/{cam}.json").read_text())[
                "render"]["window_us"]
            ev = rel.events("ra", cam, key.t_ref_us - window, key.t_ref_us)
            assert ev["t"].size > 0
            for c in ("t", "x", "y", "p"):
                np.testing.assert_array_equal(item[cam]["events"][c].numpy(), ev[c])
    # the documented dtypes and shapes
    item = ds[0]["evk4"]
    for m in ALIGNED_DTYPES | DTYPES:
        assert item[m].dtype == torch.from_numpy(np.zeros(0, {**ALIGNED_DTYPES, **DTYPES}[m])).dtype
    assert item["depth"].shape == (18, 24) and item["rgb"].shape == (18, 24, 3)
    assert item["voxel"].shape == (5, 18, 24) and item["tencode"].shape == (18, 24, 3)
    ev = item["events"]
    assert (ev["t"].dtype, ev["x"].dtype, ev["y"].dtype, ev["p"].dtype) == (
        torch.int64, torch.uint16, torch.uint16, torch.uint8)
    assert ReleaseDataset(release, "val", ["davis"], ["depth"]).keys == []


def test_collate_stacks_and_concatenates_events(release):
    ds = ReleaseDataset(release, "test", ["evk4"], ["acc", "events"])
    items = [ds[i] for i in range(3)]
    batch = collate(items)
    assert batch["recording"] == ["rb"] * 3 and batch["sample"].tolist() == [0, 1, 2]
    assert batch["evk4"]["acc"].shape == (3, 18, 24)
    ev = batch["evk4"]["events"]
    for b, it in enumerate(items):
        for c in ("t", "x", "y", "p"):
            assert torch.equal(ev[c][ev["batch"] == b], it["evk4"]["events"][c])
    assert ev["batch"].dtype == torch.int64 and ev["t"].numel() == sum(
        it["evk4"]["events"]["t"].numel() for it in items)


# torch warns that 4 workers exceed a 2-core machine's count; the test asks for 4 on purpose
@pytest.mark.filterwarnings("ignore:This DataLoader will create 4 worker processes")
def test_same_indices_same_bytes_with_0_2_4_workers(release):
    ds = ReleaseDataset(release, "train", CAMERAS, ["depth", "rgb", "voxel", "eros", "events"])
    order = [2, 0, 1, 1]
    got = []
    for workers in (0, 2, 4):
        loader = DataLoader(ds, batch_size=2, sampler=order, num_workers=workers,
                            collate_fn=collate)
        got.append([flat(b) for b in loader])
    assert got[0] == got[1] == got[2]
    assert got[0][0]["/sample"][2] == torch.tensor([2, 0]).numpy().tobytes()
    # a pickled dataset (a spawned worker's) opens its own files and reads the same
    ds[0]
    again = pickle.loads(pickle.dumps(ds))
    assert again._stores == {} and flat(again[1]) == flat(ds[1])


def copy_release(release, tmp_path):
    dst = tmp_path / "release"
    shutil.copytree(release, dst, copy_function=shutil.copy)
    return dst


def test_bad_input_is_refused_by_name(release, tmp_path):
    with pytest.raises(ReleaseIncomplete, match="no such folder"):
        ReleaseDataset(tmp_path / "nowhere", "train", ["davis"], ["depth"])
    with pytest.raises(ReleaseIncomplete, match="is .* a release folder"):
        ReleaseDataset(tmp_path, "train", ["davis"], ["depth"])
    with pytest.raises(ReleaseSelectionError, match="no split 'holdout'; a release has train"):
        ReleaseDataset(release, "holdout", ["davis"], ["depth"])
    with pytest.raises(ReleaseSelectionError, match="no camera 'kinect' .*davis, evk4"):
        ReleaseDataset(release, "train", ["kinect"], ["depth"])
    with pytest.raises(ReleaseSelectionError, match="unknown modality 'flow'; choose from depth"):
        ReleaseDataset(release, "train", ["davis"], ["depth", "flow"])
    with pytest.raises(ReleaseSelectionError, match="modalities must be a non-empty list"):
        ReleaseDataset(release, "train", ["davis"], ["depth", "depth"])
    with pytest.raises(ReleaseSelectionError, match="cameras must be a non-empty list"):
        ReleaseDataset(release, "train", [], ["depth"])
    with pytest.raises(IndexError):
        ReleaseDataset(release, "train", ["davis"], ["depth"])[3]


def test_a_release_whose_checksums_fail_is_named(release, tmp_path):
    bad = copy_release(release, tmp_path)
    sample = bad / "recordings" / "ra" / "samples" / "davis" / "000001.npz"
    data = bytearray(sample.read_bytes())
    data[-40] ^= 0xFF
    sample.write_bytes(bytes(data))
    with pytest.raises(ReleaseChecksumMismatch,
                       match=r"1 file\(s\) fail their sha256 in SHA256SUMS: "
                             r"recordings/ra/samples/davis/000001.npz$"):
        ReleaseDataset(bad, "train", ["davis"], ["depth"])
    ReleaseDataset(bad, "test", ["davis"], ["depth"])  # the other split reads none of it
    ReleaseDataset(bad, "train", ["davis"], ["depth"], verify=False)
    table = bad / "recordings" / "ra" / "events" / "evk4.parquet"
    table.write_bytes(table.read_bytes()[:-10])
    with pytest.raises(ReleaseChecksumMismatch, match="recordings/ra/events/evk4.parquet"):
        ReleaseDataset(bad, "train", ["evk4"], ["events"])
    # a member the release did not export
    meta = bad / "recordings" / "rb" / "samples" / "evk4.json"
    desc = json.loads(meta.read_text())
    del desc["members"]["rgb"]
    meta.write_text(json.dumps(desc))
    with pytest.raises(ReleaseChecksumMismatch, match="recordings/rb/samples/evk4.json"):
        ReleaseDataset(bad, "test", ["evk4"], ["rgb"])
    with pytest.raises(ReleaseSelectionError, match="evk4.json: camera evk4's samples hold no "
                                                    "rgb"):
        ReleaseDataset(bad, "test", ["evk4"], ["rgb"], verify=False)


def test_the_dataset_needs_torch_and_the_reader_does_not():
    code = ("import sys; sys.modules['torch'] = None\n"
            "import mmid.dataset\n"
            "from mmid.errors import MissingDependency\n"
            "try:\n    from mmid.dataset import ReleaseDataset\n"
            "except MissingDependency as e:\n    print(type(e).__name__, e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.startswith(MissingDependency.__name__) and "pip install 'mmid[torch]'" in out


def test_the_readme_example_runs(release):
    readme = (ROOT / "README.md").read_text()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", readme, re.S)
                if "ReleaseDataset" in b]
    assert len(block.strip().splitlines()) == 5
    env: dict = {}
    exec(block.replace('"release/0.1.0"', repr(str(release))).replace(
        "num_workers=2", "num_workers=0"), env)
    assert env["batch"]["davis"]["voxel"].shape == (3, 5, 16, 20)
