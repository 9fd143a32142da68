"""mmid.formats.npz: sample files are zipfile's layout, numpy-readable, and checksummed as written."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from mmid.errors import ConfigError
from mmid.formats import npz
from mmid.formats.file_entries import describe_file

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
    # npz reader takes them); deflated, zipfile's layout with libdeflate's stream; and the entry is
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
            npz.write_npz(f, arrays)
        if not deflate:
            assert p.read_bytes() == ref.read_bytes()
        stored_only = [(n, zipfile.ZIP_STORED if n.removesuffix(".npy") in deflate else c,
                        *rest) for n, c, *rest in _zip_layout(p)]
        assert stored_only == _zip_layout(ref)  # the same layout but the method
        with np.load(p) as z:
            for name, a in arrays.items():
                np.testing.assert_array_equal(z[name], a)
    with zipfile.ZipFile(p) as zf:  # the sparse plane was deflated, not stored
        assert zf.getinfo("voxel.npy").compress_size < zf.getinfo("voxel.npy").file_size / 4
    for bad, level, match in ((("nope",), 1, "not members"), (("voxel",), 13, "1-12"), (("voxel",), 0, "1-12")):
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


def test_every_level_deflates_to_the_same_bytes_each_time():
    rng = np.random.default_rng(5)
    plane = np.zeros((3, 64, 80), np.float32)
    plane[rng.random(plane.shape) < 0.07] = 1.5
    for level in npz.DEFLATE_LEVELS:
        a = npz.npz_bytes({"voxel": plane}, ["voxel"], level)
        assert a == npz.npz_bytes({"voxel": plane.copy()}, ["voxel"], level)
        with zipfile.ZipFile(io.BytesIO(a)) as zf:
            info = zf.getinfo("voxel.npy")
            assert info.compress_type == zipfile.ZIP_DEFLATED
            assert info.compress_size < info.file_size / 4


def test_samples_past_the_zip_limit_take_zipfiles_way_in_file_and_memory(tmp_path, monkeypatch):
    monkeypatch.setattr(npz, "_ZIP_SMALL", 16)  # as if the arrays were past 4 GiB
    arrays = {"voxel": np.zeros((4, 8), np.float32), "rgb": np.ones((2, 3, 3), np.uint8)}
    with pytest.raises(ConfigError, match="big.npz.*cannot have deflated members"):
        npz.write_sample(tmp_path / "big.npz", arrays, ["voxel"])
    assert not (tmp_path / "big.npz").exists()
    entry = npz.write_sample(tmp_path / "big.npz", arrays)
    data = (tmp_path / "big.npz").read_bytes()
    assert data == npz.npz_bytes(arrays)
    assert entry == describe_file(tmp_path / "big.npz", "big.npz")
    with np.load(tmp_path / "big.npz") as z:
        np.testing.assert_array_equal(z["rgb"], arrays["rgb"])
