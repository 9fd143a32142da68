"""mmid.export on small hand-written intermediates (docs/ARCHITECTURE.md layout)."""

from __future__ import annotations

import hashlib
import json
import os
import zipfile

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers.export_intermediates import CLOCKS, make_intermediates

from mmid.dataset import read_sample
from mmid.errors import ExportInputError, ReleaseError, ReleaseIncomplete
from mmid.export import (
    export_recording,
    ms_index,
    normalize_polarity,
    publish_with_receipt,
    raw_digest,
)
from mmid.formats import release_layout as layout
from mmid.formats.files import read_json
from mmid.formats.release_layout import RECORDED_FRAME_SCHEMA
from mmid.formats.sample_layout import depth_metres, depth_steps


def _to_ref(t, clock):
    off, drift = CLOCKS[clock]
    return np.rint(off + (1 + drift) * t.astype(np.float64)).astype(np.int64)


def test_export_layout_clock_polarity_and_index(tmp_path):
    kw = make_intermediates(tmp_path, "rec_a", seed=1, polarity_pm1=True)
    meta = export_recording(**kw)
    out = kw["out_dir"]
    src = pq.read_table(kw["ingest_dir"] / "events" / "davis.parquet")
    ev = pq.read_table(out / "events" / "davis.parquet")
    np.testing.assert_array_equal(ev.column("t").to_numpy(),
                                  _to_ref(src.column("t").to_numpy(), "davis"))
    np.testing.assert_array_equal(ev.column("p").to_numpy(),
                                  (src.column("p").to_numpy() > 0).astype(np.uint8))
    assert str(ev.schema.field("p").type) == "uint8"
    group = pq.ParquetFile(out / "events" / "davis.parquet").metadata.row_group(0)
    for c in range(4):  # zstd over delta-coded pages, every column (readers everywhere take it)
        assert group.column(c).compression == "ZSTD"
        assert "DELTA_BINARY_PACKED" in group.column(c).encodings
    assert not any(f.nullable for f in ev.schema)
    info = read_json(out / "events" / "davis.json")
    idx = np.load(out / "events" / "davis.index.npy")
    t = ev.column("t").to_numpy()
    k = np.arange(idx.size - 1)
    # index[k] is the first row at or after each millisecond edge (brute force).
    want = [int(np.argmax(t >= info["index_t0_us"] + 1000 * kk)) for kk in k]
    np.testing.assert_array_equal(idx[:-1], want)
    assert idx[-1] == t.size == info["count"]
    np.testing.assert_array_equal(idx, ms_index(t, info["index_t0_us"]))

    imu = pq.read_table(out / "imu" / "davis_imu.parquet")
    src_imu = pq.read_table(kw["ingest_dir"] / "imu" / "davis_imu.parquet")
    np.testing.assert_array_equal(imu.column("t").to_numpy(),
                                  _to_ref(src_imu.column("t").to_numpy(), "davis"))
    assert "t_record" not in imu.column_names
    fr = pq.read_table(out / "frames" / "d435i_depth.parquet")
    np.testing.assert_array_equal(
        fr.column("t").to_numpy(),
        pq.read_table(kw["ingest_dir"] / "frames" / "d435i_depth.parquet").column("t").to_numpy())
    assert read_json(out / "frames" / "davis.json")["camera_info"]["frame_id"] == "davis"
    render = read_json(out / "samples" / "davis.json")["render"]
    assert "t_end_us" not in render  # camera-clock times stay out of the release
    assert render["window_us"] == 33333
    assert render["representation_conventions"]["acc"] == "acc convention"

    # samples: every member equals its source, the index lists the files
    index = pq.read_table(out / "samples" / "evk4.parquet")
    assert index.column("file").to_pylist() == [f"samples/evk4/{i:06d}.npz" for i in range(3)]
    with np.load(out / "samples" / "evk4" / "000002.npz") as z:
        assert sorted(z.files) == sorted(["depth", "rgb", "support", "frame_shape", "acc", "sae",
                                          "behi", "tencode", "eros", "voxel"])
    z = read_sample(out / "samples" / "evk4" / "000002.npz")
    assert sorted(z) == sorted(["depth", "rgb", "acc", "sae", "behi", "tencode", "eros",
                                "voxel"])
    np.testing.assert_array_equal(
        z["voxel"], np.load(kw["render_dir"].parent / "render_frames" / "evk4" / "voxel.npy")[2])
    np.testing.assert_array_equal(
        z["depth"], depth_metres(depth_steps(np.load(kw["aligned_dir"] / "evk4" / "depth.npy")[2])))
    # the render stage's files themselves: hard links, never a second copy
    rendered = kw["render_dir"] / "evk4" / "000002.npz"
    assert (out / "samples" / "evk4" / "000002.npz").stat().st_ino == rendered.stat().st_ino

    bag_sha = hashlib.sha256(kw["bag"].read_bytes()).hexdigest()
    assert meta["raw"] == {"name": "rec_a.bag", "size": 4096, "sha256": bag_sha}
    assert meta["clocks"]["davis"]["offset_us"] == CLOCKS["davis"][0]
    assert "split" not in meta["row"]
    files = read_json(out / "files.json")
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert sorted(files) == [f for f in on_disk if f != "files.json"]
    for rel, entry in files.items():
        assert entry["sha256"] == hashlib.sha256((out / rel).read_bytes()).hexdigest(), rel
    assert files["events/evk4.parquet"]["rows"] == 4000
    # random frames: every pixel is in the support
    assert files["samples/davis/000000.npz"]["members"]["voxel"] == "float32[5, 320]"
    # every file is where the release layout names it
    named = {layout.META, layout.SYNC, layout.CALIBRATION, layout.INGEST_REPORT}
    for cam in ("davis", "evk4"):
        named |= {layout.event_table(cam), layout.event_index(cam), layout.event_meta(cam),
                  layout.sample_table(cam), layout.sample_meta(cam),
                  *(layout.sample_file(cam, i) for i in range(3))}
    for stream in ("d435i_color", "d435i_depth", "davis"):
        named |= {layout.frame_stack(stream), layout.frame_table(stream),
                  layout.frame_meta(stream)}
    named |= {layout.imu_table(imu) for imu in ("d435i_imu", "davis_imu")}
    assert set(files) == named


def test_publish_links_the_listed_files_and_writes_a_receipt(tmp_path):
    kw = make_intermediates(tmp_path, "rec_p", seed=8, cameras=("davis",))
    export_recording(**kw)
    (kw["out_dir"] / ".snakemake_timestamp").write_text("")  # bookkeeping, not data
    dst = tmp_path / "release" / "recordings" / "rec_p"
    receipt = tmp_path / "publish" / "rec_p.json"
    n = publish_with_receipt("rec_p", kw["out_dir"], str(dst), receipt)
    listed = read_json(kw["out_dir"] / layout.FILES)
    assert n == len(listed) + 1 and not (dst / ".snakemake_timestamp").exists()
    assert (dst / layout.META).stat().st_ino == (kw["out_dir"] / layout.META).stat().st_ino
    assert read_json(receipt) == {"recording": "rec_p", "published": str(dst), "files": n}
    (kw["out_dir"] / layout.FILES).unlink()
    with pytest.raises(ReleaseIncomplete, match="not a complete export"):
        publish_with_receipt("rec_p", kw["out_dir"], str(dst), receipt)


def test_export_is_byte_reproducible(tmp_path):
    kw = make_intermediates(tmp_path, "rec_b", seed=2)
    export_recording(**kw)
    first = read_json(kw["out_dir"] / "files.json")
    first_bytes = (kw["out_dir"] / "files.json").read_bytes()
    kw2 = dict(kw, out_dir=tmp_path / "again" / "export")
    export_recording(**kw2)
    assert (kw2["out_dir"] / "files.json").read_bytes() == first_bytes
    assert read_json(kw2["out_dir"] / "meta.json") == read_json(kw["out_dir"] / "meta.json")
    assert first  # non-empty listing


def test_export_options_select_and_cast(tmp_path):
    sample_opts = {"representations": ["acc", "sae"], "aligned": ["depth"],
                   "dtypes": {"sae": "float16"}, "deflate": ["depth", "sae"]}
    kw = make_intermediates(tmp_path, "rec_c", seed=3, cameras=("davis",),
                            sample_opts=sample_opts)
    kw["options"] = {**sample_opts, "frames": []}
    export_recording(**kw)
    out = kw["out_dir"]
    with np.load(out / "samples" / "davis" / "000001.npz") as z:
        assert sorted(z.files) == ["acc", "depth", "frame_shape", "sae", "support"]
        assert z["sae"].dtype == np.float16
    with zipfile.ZipFile(out / "samples" / "davis" / "000001.npz") as zf:
        assert {i.filename: i.compress_type for i in zf.infolist()} == {
            "depth.npy": zipfile.ZIP_DEFLATED, "acc.npy": zipfile.ZIP_STORED,
            "sae.npy": zipfile.ZIP_DEFLATED, "support.npy": zipfile.ZIP_DEFLATED,
            "frame_shape.npy": zipfile.ZIP_STORED}
    assert not (out / "frames").exists() or not any((out / "frames").iterdir())
    assert read_json(out / "samples" / "davis.json")["members"]["sae"]["dtype"] == "float16"


def test_a_stream_recorded_compressed_goes_out_as_recorded(tmp_path):
    import cv2

    kw = make_intermediates(tmp_path, "rec_j", seed=5, cameras=("davis",))
    ingest = kw["ingest_dir"]
    color = np.load(ingest / "frames" / "d435i_color.npy")
    jpegs = [cv2.imencode(".jpg", f[:, :, ::-1])[1].tobytes() for f in color]
    recorded = ingest / "frames" / "recorded" / "d435i_color.parquet"
    recorded.parent.mkdir()
    pq.write_table(pa.table({"index": np.arange(len(jpegs)), "format": ["rgb8; jpeg compressed "
                             "bgr8"] * len(jpegs), "data": jpegs}, RECORDED_FRAME_SCHEMA),
                   recorded)
    export_recording(**kw)
    out = kw["out_dir"]
    got = pq.read_table(out / layout.recorded_frames("d435i_color"))
    assert got.column("data").to_pylist() == jpegs  # the bytes as recorded
    assert not (out / layout.frame_stack("d435i_color")).exists()
    assert (out / layout.frame_stack("d435i_depth")).exists()  # raw streams: decoded
    desc = read_json(out / layout.frame_meta("d435i_color"))
    assert desc["count"] == len(jpegs) and desc["stored"].startswith("as recorded")
    files = read_json(out / "files.json")
    assert files[layout.recorded_frames("d435i_color")]["rows"] == len(jpegs)
    # export.frames_as_recorded: false releases the decoded stack instead
    kw2 = make_intermediates(tmp_path / "b", "rec_j", seed=5, cameras=("davis",))
    (kw2["ingest_dir"] / "frames" / "recorded").mkdir()
    (kw2["ingest_dir"] / "frames" / "recorded" / "d435i_color.parquet").write_bytes(
        recorded.read_bytes())
    kw2["options"] = {**kw2["options"], "frames_as_recorded": False}
    export_recording(**kw2)
    assert (kw2["out_dir"] / layout.frame_stack("d435i_color")).exists()
    assert not (kw2["out_dir"] / layout.recorded_frames("d435i_color")).exists()
    # kept as recorded only (ingest's default): released as recorded, or decoded here, the
    # frames a decoding of the recorded bytes gives
    for sub, as_recorded in (("d", True), ("e", False)):
        kw4 = make_intermediates(tmp_path / sub, "rec_j", seed=5, cameras=("davis",))
        (kw4["ingest_dir"] / "frames" / "d435i_color.npy").unlink()
        (kw4["ingest_dir"] / "frames" / "recorded").mkdir()
        (kw4["ingest_dir"] / "frames" / "recorded" / "d435i_color.parquet").write_bytes(
            recorded.read_bytes())
        kw4["options"] = {**kw4["options"], "frames_as_recorded": as_recorded}
        export_recording(**kw4)
        out4 = kw4["out_dir"]
        assert (out4 / layout.recorded_frames("d435i_color")).exists() == as_recorded
        assert (out4 / layout.frame_stack("d435i_color")).exists() == (not as_recorded)
        if not as_recorded:
            decoded = np.stack([cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR_RGB)
                                for j in jpegs])
            assert np.array_equal(np.load(out4 / layout.frame_stack("d435i_color")), decoded)
        assert read_json(out4 / layout.frame_meta("d435i_color"))["shape"] == list(color.shape[1:])
    # a recorded table that does not match the decoded stack is refused, naming it
    kw3 = make_intermediates(tmp_path / "c", "rec_j", seed=5, cameras=("davis",))
    bad = kw3["ingest_dir"] / "frames" / "recorded" / "d435i_color.parquet"
    bad.parent.mkdir()
    pq.write_table(got.slice(1), bad)
    with pytest.raises(ExportInputError, match="recorded frames"):
        export_recording(**kw3)
    assert not kw3["out_dir"].exists()


def test_export_bad_input_names_the_file_and_leaves_nothing(tmp_path):
    kw = make_intermediates(tmp_path, "rec_d", seed=4)
    os.remove(kw["render_dir"] / "evk4" / "000001.npz")
    with pytest.raises(ReleaseIncomplete, match=r"evk4/000001\.npz: missing"):
        export_recording(**kw)
    assert not kw["out_dir"].exists()
    assert not list(kw["out_dir"].parent.glob(".export.tmp*"))

    kw = make_intermediates(tmp_path / "b", "rec_e", seed=5)
    listing = kw["render_dir"] / "davis" / "files.json"
    entries = read_json(listing)
    del entries["000002.npz"]
    listing.write_text(json.dumps(entries))
    with pytest.raises(ExportInputError, match=r"davis/files\.json: lists 2 sample files"):
        export_recording(**kw)

    # the samples' table render kept is not the one it rendered from (damaged, or replaced
    # by hand after a new reprojection): the files hold the old depth and RGB
    kw = make_intermediates(tmp_path / "g", "rec_g", seed=7)
    samples = kw["render_dir"] / "evk4" / "samples.parquet"
    pq.write_table(pq.read_table(samples).slice(0, 2), samples)
    with pytest.raises(ExportInputError, match=r"evk4: rendered from other aligned samples"):
        export_recording(**kw)
    # without render's copy (a render made without one), the aligned directory's is read
    kw = make_intermediates(tmp_path / "h", "rec_h", seed=7)
    (kw["render_dir"] / "evk4" / "samples.parquet").unlink()
    samples = kw["aligned_dir"] / "evk4" / "samples.parquet"
    pq.write_table(pq.read_table(samples).slice(0, 2), samples)
    with pytest.raises(ExportInputError, match=r"evk4: rendered from other aligned samples"):
        export_recording(**kw)
    with pytest.raises(ReleaseIncomplete, match="aligned samples missing"):
        export_recording(**{**kw, "aligned_dir": None})

    # sample files rendered under other export options are refused, not relabelled
    kw = make_intermediates(tmp_path / "c", "rec_f", seed=6)
    kw["options"] = {"dtypes": {"sae": "float16"}}
    with pytest.raises(ReleaseError, match="render again"):
        export_recording(**kw)
    assert not kw["out_dir"].exists()


def test_polarity_conventions():
    for p in (np.array([0, 1, 1]), np.array([-1, 1, 1]), np.array([False, True, True])):
        np.testing.assert_array_equal(normalize_polarity(p), [0, 1, 1])


def test_raw_digest_file_dir_and_touch(tmp_path):
    f = tmp_path / "x.bag"
    f.write_bytes(b"abc" * 1000)
    cache = tmp_path / "cache"
    d1 = raw_digest(f, cache)
    assert d1 == {"size": 3000, "sha256": hashlib.sha256(b"abc" * 1000).hexdigest()}
    os.utime(f, ns=(1, 10**18))  # touched, unchanged: same digest
    assert raw_digest(f, cache) == d1
    f.write_bytes(b"abd" * 1000)  # changed content: the stat signature misses the cache
    os.utime(f, ns=(1, 10**18 + 5))
    assert raw_digest(f, cache)["sha256"] != d1["sha256"]
    bag = tmp_path / "bagdir"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("m")
    (bag / "b_0.db3").write_bytes(b"db")
    listing = (f"{hashlib.sha256(b'db').hexdigest()}  b_0.db3\n"
               f"{hashlib.sha256(b'm').hexdigest()}  metadata.yaml\n")
    assert raw_digest(bag) == {"size": 3,
                               "sha256": hashlib.sha256(listing.encode()).hexdigest()}
    with pytest.raises(ReleaseIncomplete, match="not found"):
        raw_digest(tmp_path / "nope.bag")
