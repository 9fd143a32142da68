"""mmid.npz: sample files are zipfile's layout, numpy-readable, and checksummed as written."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from mmid import npz
from mmid.errors import ConfigError
from mmid.export import describe_file

LAYOUTS = ((), ("a",), ("a", "b"))  # every member stored, one deflated, all deflated


def test_npz_bytes_deterministic_and_loadable(tmp_path):
    arrays = {"a": np.arange(12, dtype=np.float32).reshape(3, 4), "b": np.ones(5, np.uint8)}
    for deflate in LAYOUTS:
        b1, b2 = npz.npz_bytes(arrays, deflate), npz.npz_bytes(arrays, deflate)
        assert b1 == b2
        p = tmp_path / f"{len(deflate)}.npz"
        p.write_bytes(b1)
        with np.load(p) as z:
            np.testing.assert_array_equal(z["a"], arrays["a"])
        assert describe_file(p, p.name)["members"] == {"a": "float32[3, 4]", "b": "uint8[5]"}


def _zip_layout(path):
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None  # every member's local header, data and CRC-32 agree
        return [(i.filename, i.compress_type, i.CRC, i.file_size, i.date_time, i.external_attr,
                 i.create_system, i.create_version, i.extract_version, i.flag_bits)
                for i in zf.infolist()]


def test_write_sample_bytes_and_entry_match_zipfile(tmp_path, monkeypatch):
    # Stored, the one-pass writer gives zipfile's bytes (so samples stay identical and every
    # npz reader takes them); deflated, zipfile's layout with ISA-L's stream; and the entry is
    # what describe_file computes from the file.
    monkeypatch.setattr(npz, "_BLOCK", 7)  # many blocks per member, a partial last
    rng = np.random.default_rng(3)
    sparse = np.zeros((40, 30), np.float32)
    sparse[rng.integers(0, 40, 50), rng.integers(0, 30, 50)] = rng.random(50)
    arrays = {"depth": rng.random((5, 6), dtype=np.float32),
              "rgb": rng.integers(0, 255, (5, 6, 3), dtype=np.uint8), "voxel": sparse,
              "empty": np.zeros((0, 4), np.float32), "scalar": np.float64(2.5)}
    for deflate in ((), ("voxel", "empty"), tuple(arrays)):
        p = tmp_path / f"{len(deflate)}.npz"
        entry = npz.write_sample(p, arrays, deflate)
        assert p.read_bytes() == npz.npz_bytes(arrays, deflate)
        assert entry == describe_file(p, p.name)
        ref = tmp_path / f"ref{len(deflate)}.npz"
        with open(ref, "wb") as f:
            npz.write_npz(f, arrays, deflate)
        if not deflate:
            assert p.read_bytes() == ref.read_bytes()
        assert _zip_layout(p) == _zip_layout(ref)
        with np.load(p) as z:
            for name, a in arrays.items():
                np.testing.assert_array_equal(z[name], a)
    with zipfile.ZipFile(p) as zf:  # the sparse plane was deflated, not stored
        assert zf.getinfo("voxel.npy").compress_size < zf.getinfo("voxel.npy").file_size / 4
    for bad, level, match in ((("nope",), 1, "not members"), (("voxel",), 7, "0-3")):
        with pytest.raises(ValueError, match=match):
            npz.write_sample(tmp_path / "bad.npz", arrays, bad, level)
    assert not (tmp_path / "bad.npz").exists()


def test_deflated_members_shrink_sparse_planes():
    plane = np.zeros((5, 72, 128), np.float32)
    plane[:, ::10, ::10] = 1.0
    stored = npz.npz_bytes({"voxel": plane})
    deflated = npz.npz_bytes({"voxel": plane}, ["voxel"])
    assert len(deflated) < len(stored) / 10


def test_only_floats_change_dtype():
    assert npz.cast_member("sae", np.ones(3, np.float32), {"sae": "float16"}).dtype == np.float16
    a = np.ones(3, np.float32)
    assert npz.cast_member("sae", a, {}) is a
    with pytest.raises(ConfigError, match="'acc' .*only floating-point"):
        npz.cast_member("acc", np.ones(3, np.int8), {"acc": "float16"})


def test_zip64_fallback_deflates_at_level_0_too():
    # write_npz (zipfile, zlib) serves samples past 4 GiB: ISA-L's fastest level 0 must still
    # deflate there (zlib's 0 would store)
    plane = np.zeros((64, 64), np.float32)
    buf = io.BytesIO()
    npz.write_npz(buf, {"voxel": plane}, ["voxel"], 0)
    with zipfile.ZipFile(buf) as zf:
        info = zf.getinfo("voxel.npy")
        assert info.compress_type == zipfile.ZIP_DEFLATED
        assert info.compress_size < info.file_size / 10


def test_samples_past_the_zip_limit_take_zipfiles_way_in_file_and_memory(tmp_path, monkeypatch):
    monkeypatch.setattr(npz, "_ZIP_SMALL", 16)  # as if the arrays were past 4 GiB
    arrays = {"voxel": np.zeros((4, 8), np.float32), "rgb": np.ones((2, 3, 3), np.uint8)}
    entry = npz.write_sample(tmp_path / "big.npz", arrays, ["voxel"])
    data = (tmp_path / "big.npz").read_bytes()
    assert data == npz.npz_bytes(arrays, ["voxel"])
    assert entry == describe_file(tmp_path / "big.npz", "big.npz")
    with np.load(tmp_path / "big.npz") as z:
        np.testing.assert_array_equal(z["rgb"], arrays["rgb"])
