"""mmid.npz: sample files are zipfile's bytes, numpy-readable, and checksummed as written."""

from __future__ import annotations

import numpy as np
import pytest

from mmid import npz
from mmid.errors import ConfigError
from mmid.export import describe_file


def test_npz_bytes_deterministic_and_loadable(tmp_path):
    arrays = {"a": np.arange(12, dtype=np.float32).reshape(3, 4), "b": np.ones(5, np.uint8)}
    for comp in ("stored", "deflate"):
        b1, b2 = npz.npz_bytes(arrays, comp), npz.npz_bytes(arrays, comp)
        assert b1 == b2
        p = tmp_path / f"{comp}.npz"
        p.write_bytes(b1)
        with np.load(p) as z:
            np.testing.assert_array_equal(z["a"], arrays["a"])
        assert describe_file(p, p.name)["members"] == {"a": "float32[3, 4]", "b": "uint8[5]"}


def test_write_sample_bytes_and_entry_match_zipfile(tmp_path, monkeypatch):
    # The one-pass writer must give zipfile's bytes (so samples stay identical and every npz
    # reader takes them) and the entry describe_file would compute from the file.
    monkeypatch.setattr(npz, "_HASH_BLOCK", 7)  # many blocks per member, a partial last
    rng = np.random.default_rng(3)
    arrays = {"depth": rng.random((5, 6), dtype=np.float32),
              "rgb": rng.integers(0, 255, (5, 6, 3), dtype=np.uint8),
              "empty": np.zeros((0, 4), np.float32), "scalar": np.float64(2.5)}
    for comp in ("stored", "deflate"):
        p = tmp_path / f"{comp}.npz"
        entry = npz.write_sample(p, arrays, comp)
        assert p.read_bytes() == npz.npz_bytes(arrays, comp)
        assert entry == describe_file(p, p.name)
        with np.load(p) as z:
            for name, a in arrays.items():
                np.testing.assert_array_equal(z[name], a)


def test_only_floats_change_dtype():
    assert npz.cast_member("sae", np.ones(3, np.float32), {"sae": "float16"}).dtype == np.float16
    a = np.ones(3, np.float32)
    assert npz.cast_member("sae", a, {}) is a
    with pytest.raises(ConfigError, match="'acc' .*only floating-point"):
        npz.cast_member("acc", np.ones(3, np.int8), {"acc": "float16"})
