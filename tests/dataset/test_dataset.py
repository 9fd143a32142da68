"""mmid.dataset: open a built release and read samples and events with numpy/pyarrow."""

from __future__ import annotations

import io
import struct
import subprocess
import sys
import zipfile
import zlib

import numpy as np
import pyarrow.parquet as pq
import pytest

from mmid.dataset import open_release, read_npz, read_sample
from mmid.errors import ReleaseChecksumMismatch, ReleaseCorrupt, ReleaseError, ReleaseIncomplete
from mmid.formats.npz import npz_bytes
from mmid.formats.sample_layout import SPARSE, compact_members, depth_metres, depth_steps


@pytest.fixture
def release(small_release):
    return small_release


def test_samples_of_a_split(release):
    rel = open_release(release / "release")
    assert rel.splits["train"] == ["ra"] and rel.splits["test"] == ["rb"]
    items = list(rel.samples("train", "davis", modalities=["depth", "acc"]))
    assert [it["index"] for it in items] == [0, 1, 2]
    src = np.load(release / "work" / "ra" / "aligned" / "davis" / "depth.npy")
    # float32 metres, each within half a 0.1-mm step of reproject's
    assert items[1]["depth"].dtype == np.float32
    np.testing.assert_array_equal(items[1]["depth"], depth_metres(depth_steps(src[1])))
    assert np.abs(items[1]["depth"] - src[1]).max() <= 0.5e-4 + 1e-6
    assert set(items[0]) == {"depth", "acc", "rec", "index", "t_ref"}
    full = rel.sample("rb", "evk4", 2)
    assert full["voxel"].shape == (5, 18, 24) and full["tencode"].shape == (18, 24, 3)
    with pytest.raises(ReleaseIncomplete, match="no member"):
        rel.sample("rb", "evk4", 0, modalities=["nope"])
    with pytest.raises(ReleaseIncomplete, match="no split"):
        next(rel.samples("holdout", "davis"))
    with pytest.raises(ReleaseIncomplete, match="no sample 7"):
        rel.sample("rb", "evk4", 7)
    with pytest.raises(ReleaseIncomplete, match="no such recording"):
        rel.meta("rz")


def test_the_cards_numpy_recipe_reads_what_mmid_dataset_reads(tmp_path):
    """The dataset card's reading without mmid: numpy alone gives read_sample's arrays."""
    rng = np.random.default_rng(8)
    h, w = 9, 11
    hit = rng.random((h, w)) < 0.15
    frames = {"depth": depth_steps(rng.uniform(0.3, 9.0, (h, w)).astype(np.float32)),
              "acc": np.where(hit, rng.integers(-1, 2, (h, w)), 0).astype(np.int8),
              "sae": np.where(hit, rng.random((h, w)), 0).astype(np.float32),
              "behi": hit.astype(np.uint8),
              "voxel": np.where(hit, rng.normal(size=(5, h, w)), 0).astype(np.float32)}
    path = tmp_path / "000000.npz"
    path.write_bytes(npz_bytes(compact_members(frames, list(SPARSE)), ["depth", "voxel"]))
    want = read_sample(path)
    z = np.load(path)
    np.testing.assert_allclose(z["depth"] / 10000, want["depth"], rtol=1e-7, atol=0)
    h, w = z["frame_shape"]
    voxel = np.zeros((z["voxel"].shape[0], h * w), z["voxel"].dtype)
    voxel[:, z["support"]] = z["voxel"]
    assert voxel.reshape(-1, h, w).tobytes() == want["voxel"].tobytes() \
        == frames["voxel"].tobytes()
    for name in ("acc", "sae", "behi"):
        out = np.zeros(h * w, z[name].dtype)
        out[z["support"]] = z[name]
        assert out.reshape(h, w).tobytes() == want[name].tobytes() == frames[name].tobytes()
    assert 0 < z["support"].size < h * w  # the recipe was needed: the file is sparse


def test_events_window_matches_brute_force(release):
    rel = open_release(release / "release")
    t = pq.read_table(release / "release" / "recordings" / "ra" / "events" / "evk4.parquet")
    tt = t.column("t").to_numpy()
    t0, t1 = int(tt[100]) + 17, int(tt[3000]) - 3
    ev = rel.events("ra", "evk4", t0, t1)
    keep = (tt >= t0) & (tt < t1)
    np.testing.assert_array_equal(ev["t"], tt[keep])
    np.testing.assert_array_equal(ev["x"], t.column("x").to_numpy()[keep])
    assert rel.events("ra", "evk4", 0, 10)["t"].size == 0


def test_open_release_rejects_a_non_release(tmp_path):
    with pytest.raises(ReleaseIncomplete, match="release folder"):
        open_release(tmp_path)


def test_the_reader_imports_numpy_pyarrow_and_light_mmid_modules_only():
    code = ("import sys, mmid.dataset; print(' '.join(sorted(m for m in sys.modules "
            "if m.startswith('mmid') or m.split('.')[0] in ('scipy', 'cv2', 'numba', 'torch', "
            "'yaml', 'matplotlib'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert set(out) <= {"mmid", "mmid.dataset", "mmid.dataset.reader", "mmid.dataset.verify",
                        "mmid.errors", "mmid.formats", "mmid.formats.release_layout",
                        "mmid.formats.sample_layout", "mmid.formats.files",
                        "mmid.formats.checksums", "mmid.formats.file_entries"}, out


def _zip_with_crc(path, name: str, payload: bytes, crc: int) -> None:
    """A zip of one deflated member whose directory records ``crc``, not the payload's."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr(name, payload)
    data = bytearray(path.read_bytes())
    for sig, at in ((b"PK\x03\x04", 14), (b"PK\x01\x02", 16)):  # local header, directory
        pos = data.index(sig)
        data[pos + at:pos + at + 4] = struct.pack("<I", crc)
    path.write_bytes(bytes(data))


def test_a_damaged_header_of_a_deflated_member_fails_its_crc(tmp_path):
    """The header is parsed before the member's CRC-32 is known: every single-bit change of
    it must still come out as the CRC failure, never as an allocation or a numpy error."""
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.arange(24, dtype=np.float32).reshape(4, 6))
    good = buf.getvalue()
    header_len = good.index(b"\n") + 1
    p = tmp_path / "s.npz"
    for bit in range(8 * header_len):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        _zip_with_crc(p, "a.npy", bytes(bad), zlib.crc32(good))
        with pytest.raises(ReleaseChecksumMismatch, match="CRC-32"):
            read_npz(p)
    _zip_with_crc(p, "a.npy", good, zlib.crc32(good))
    np.testing.assert_array_equal(read_npz(p)["a"], np.arange(24).reshape(4, 6))


def test_read_npz_equals_numpy_load(tmp_path):
    rng = np.random.default_rng(3)
    arrays = {"a": rng.random((4, 5), dtype=np.float32), "b": rng.integers(0, 9, (2, 3, 3)),
              "c": np.asfortranarray(rng.random((3, 2))), "e": np.zeros((0, 4), np.uint8),
              # inflated over several chunks (mmid.dataset._INFLATE_CHUNK)
              "big": np.where(rng.random((3, 700, 600)) < 0.05, rng.random((3, 700, 600)), 0)}
    for deflate in ((), ("a", "e"), tuple(arrays)):
        p = tmp_path / f"{len(deflate)}.npz"
        p.write_bytes(npz_bytes(arrays, deflate))
        got = read_npz(p)
        with np.load(p) as z:
            for k in arrays:
                np.testing.assert_array_equal(got[k], z[k])
                assert got[k].dtype == z[k].dtype and got[k].shape == z[k].shape
                assert got[k].flags.writeable
    with pytest.raises(ReleaseIncomplete, match="no member"):
        read_npz(p, ["zz"])
    # a damaged deflated member is named (its stream follows the 30-byte header and name)
    data = bytearray(npz_bytes({"a": np.zeros((50, 50), np.float32)}, ["a"]))
    data[35:43] = b"\xff" * 8
    p.write_bytes(bytes(data))
    with pytest.raises(ReleaseCorrupt, match="member 'a' is corrupt"):
        read_npz(p)
    # damage the stream still inflates to the right length reports as the CRC-32 numpy checks
    good = npz_bytes({"a": np.arange(100, dtype=np.uint8)}, ["a"])
    for at in range(35, len(good) - 120):
        data = bytearray(good)
        data[at] ^= 0x01
        p.write_bytes(bytes(data))
        try:
            read_npz(p)
        except ReleaseChecksumMismatch:
            break
        except ReleaseError:  # other damage (a stream that no longer inflates) comes first
            continue
    else:
        pytest.fail("no single-bit change made read_npz report a CRC-32 failure")
    # a stored member that is not an .npy names the member
    p.write_bytes(npz_bytes({"a": np.zeros(3)}).replace(b"\x93NUMPY", b"\x93NUMPZ"))
    with pytest.raises(ReleaseCorrupt, match="member 'a' is not a .npy"):
        read_npz(p)


def test_frames_read_decoded_whichever_form_the_release_holds(tmp_path):
    import cv2
    import pyarrow as pa
    from helpers.export_intermediates import make_intermediates

    from mmid.export import export_recording
    from mmid.formats import release_layout as layout
    from mmid.formats.release_layout import RECORDED_FRAME_SCHEMA
    from mmid.release import build_release

    kw = make_intermediates(tmp_path, "rj", seed=5, cameras=("davis",))
    frames = kw["ingest_dir"] / "frames"
    color = np.load(frames / "d435i_color.npy")
    jpegs = [cv2.imencode(".jpg", f[:, :, ::-1])[1].tobytes() for f in color]
    (frames / "d435i_color.npy").unlink()  # kept as recorded only, as ingest does
    (frames / "recorded").mkdir()
    pq.write_table(pa.table({"index": np.arange(len(jpegs)),
                             "format": ["rgb8; jpeg compressed bgr8"] * len(jpegs),
                             "data": jpegs}, RECORDED_FRAME_SCHEMA),
                   frames / "recorded" / "d435i_color.parquet", row_group_size=2)
    kw["out_dir"] = tmp_path / "release" / "recordings" / "rj"
    export_recording(**kw)
    build_release("1", {"rj": dict(kw["row"], split="train")}, tmp_path / "release" /
                  "recordings", tmp_path / "release", {}, {})
    rel = open_release(tmp_path / "release")
    with rel.frames("rj", "d435i_color") as rows:
        assert rows.shape == color.shape and rows.dtype == np.uint8
        for i in reversed(range(rows.shape[0])):
            want = cv2.imdecode(np.frombuffer(jpegs[i], np.uint8), cv2.IMREAD_COLOR_RGB)
            assert np.array_equal(rows.row(i), want)
    depth = np.load(kw["out_dir"] / layout.frame_stack("d435i_depth"))
    with rel.frames("rj", "d435i_depth") as rows:  # a raw stream, released decoded
        assert np.array_equal(rows.row(1), depth[1])
    with pytest.raises(ReleaseIncomplete, match="no evk4_frames frames"):
        rel.frames("rj", "evk4_frames")
    recorded = kw["out_dir"] / layout.recorded_frames("d435i_color")
    recorded.unlink()  # the release's link; the work copy stays
    pq.write_table(pa.table({"index": [0, 1], "format": ["jpeg", "jpeg"],
                             "data": [jpegs[0], b"\xff\xd8 not a jpeg \xff\xd9"]},
                            RECORDED_FRAME_SCHEMA), recorded)
    with pytest.raises(ReleaseCorrupt, match="frame 1"):
        rel.frames("rj", "d435i_color").row(1)
    stack = kw["out_dir"] / layout.frame_stack("d435i_depth")
    cut = stack.read_bytes()[:-1]
    stack.unlink()  # the release's link; the work copy stays
    stack.write_bytes(cut)
    with pytest.raises(ReleaseCorrupt, match="d435i_depth.npy: not a readable .npy stack"):
        rel.frames("rj", "d435i_depth")
