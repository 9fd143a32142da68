"""atomic_path on a file system that fills: a typed error naming the output, nothing left over."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers.small_fs import fill, small_fs

from mmid.errors import DiskFull
from mmid.formats.files import atomic_path, write_json


@pytest.fixture()
def fs(tmp_path):
    with small_fs(tmp_path / "fs", 4) as m:
        yield m


def _leftovers(d):
    return sorted(p.name for p in d.rglob("*") if ".tmp-" in p.name)


def test_a_file_too_big_for_the_disk_names_it_and_keeps_the_old_one(fs):
    target = fs / "out" / "depth.npy"
    with atomic_path(target) as tmp, open(tmp, "wb") as f:
        np.save(f, np.zeros(10, np.float32))
    before = target.read_bytes()
    with pytest.raises(DiskFull) as e, atomic_path(target) as tmp:
        with open(tmp, "wb") as f:
            np.save(f, np.zeros(2_000_000, np.float32))  # 8 MB on a 4 MB file system
    assert str(target) in str(e.value) and str(fs) in str(e.value)
    assert target.read_bytes() == before  # the complete earlier version stays
    assert _leftovers(fs) == []


def test_a_directory_output_that_fills_the_disk_names_the_file_and_leaves_nothing(fs):
    target = fs / "work" / "rec" / "render"
    with pytest.raises(DiskFull) as e, atomic_path(target) as tmp:
        (tmp / "davis").mkdir(parents=True)
        (tmp / "davis" / "000000.npz").write_bytes(b"\0" * 1000)
        with open(tmp / "davis" / "000001.npz", "wb") as f:
            for _ in range(8):
                f.write(b"\1" * (1 << 20))
    assert f"{target}: no space left on {fs} while writing {target}/davis/000001.npz" \
        in str(e.value)
    assert not target.exists()
    assert _leftovers(fs) == []


def test_pyarrow_running_out_of_space_is_named_too(fs):
    # pyarrow removes its own half-written file, so the output itself is named.
    target = fs / "work" / "rec" / "export"
    with pytest.raises(DiskFull) as e, atomic_path(target) as tmp:
        (tmp / "events").mkdir(parents=True)
        n = 3_000_000
        pq.write_table(pa.table({"t": np.arange(n, dtype=np.int64)}),
                       tmp / "events" / "davis.parquet", compression="none")
    assert str(e.value).startswith(f"{target}: no space left on {fs}")
    assert not target.exists()
    assert _leftovers(fs) == []
    # the removed temporary gave its space back: the next output fits
    write_json(target.with_name("sync.json"), {"ok": True})
    assert (fs / "work" / "rec" / "sync.json").is_file()


def test_a_full_disk_before_the_first_byte_is_still_named(fs):
    filler = fill(fs, 0)
    target = fs / "deep" / "er" / "sync.json"
    with pytest.raises(DiskFull) as e:
        write_json(target, {"clocks": list(range(100_000))})
    assert str(target) in str(e.value)
    assert _leftovers(fs) == []
    filler.unlink()
    write_json(target, {"clocks": [1, 2]})
    assert target.read_text().startswith("{")


def test_temporaries_a_killed_run_left_are_removed(tmp_path):
    target = tmp_path / "render"
    stale_dir = tmp_path / ".render.tmp-999999"
    (stale_dir / "davis").mkdir(parents=True)
    (stale_dir / "davis" / "000000.npz").write_bytes(b"partial")
    stale_file = tmp_path / ".render.tmp-1"
    stale_file.write_bytes(b"partial")
    other = tmp_path / ".render2.tmp-5"  # another output's temporary: not this one's to remove
    other.write_bytes(b"x")
    with atomic_path(target) as tmp:
        tmp.mkdir()
        (tmp / "files.json").write_text("{}\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".render2.tmp-5", "render"]
