"""A synthetic bag written onto a full disk: DiskFull naming the bag, nothing left behind, and a
stage a killed run left is cleared by the next write."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers.small_fs import fill, small_fs

from mmid.errors import DiskFull
from mmid.rig import load_rig
from mmid.synth import make_arrays
from mmid.synth.writer import write_bag

ROOT = Path(__file__).resolve().parents[2]
SPEC = {"id": "full", "seed": 5, "duration_s": 0.3, "bag_format": "mcap",
        "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05}}


@pytest.fixture(scope="module")
def rec():
    return make_arrays(SPEC, load_rig(ROOT / "calibration" / "rig.yaml"))


def test_a_bag_that_fills_the_disk_is_named_and_leaves_nothing(rec, tmp_path):
    with small_fs(tmp_path / "fs", 4) as fs:
        filler = fill(fs, 64 << 10)
        with pytest.raises(DiskFull) as err:
            write_bag(rec, fs / "full")
        assert str(err.value).startswith(f"{fs / 'full'}:")  # names the bag being written
        assert sorted(p.name for p in fs.iterdir()) == ["filler.bin"]
        filler.unlink()
        bag, counts = write_bag(rec, fs / "full")
        assert bag.exists() and sum(counts.values()) > 0


def test_a_stage_a_killed_run_left_is_removed(rec, tmp_path):
    stale = tmp_path / ".full.stage-999999"
    (stale / "full").mkdir(parents=True)
    write_bag(rec, tmp_path / "full")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["full"]
