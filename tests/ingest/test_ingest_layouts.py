"""Every layout realsense2_camera writes for the D435i, written by mmid.synth's recorder
variants and ingested into the same intermediates as the raw twin (within what the layout
loses: JPEG's compression, YUYV's chroma subsampling)."""

from __future__ import annotations

import dataclasses
import json
import struct
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from mmid.formats.frame_rows import read_frames
from mmid.formats.images import ImageDecodeError, decode_rvl
from mmid.formats.ingest_layout import IngestLayout
from mmid.ingest import inspect_bag, run_ingest
from mmid.rig import invert_transform, load_rig
from mmid.synth import make_arrays
from mmid.synth.messages import rvl_encode
from mmid.synth.spec import resolve_recorder
from mmid.synth.writer import aligned_depth, write_bag

ROOT = Path(__file__).resolve().parents[2]
SPEC = {"id": "lay", "seed": 5, "duration_s": 0.3, "bag_format": "ros1",
        "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05}}


@pytest.fixture(scope="module")
def rec():
    return make_arrays(SPEC, load_rig(ROOT / "calibration" / "rig.yaml"))


def _ingest(rec, tmp, recorder: str | None, fmt: str = "ros1"):
    spec = dict(rec.spec, bag_format=fmt)
    if recorder:
        spec["recorder"] = resolve_recorder(recorder, "test")
    else:
        spec.pop("recorder", None)
    r = dataclasses.replace(rec, spec=spec)
    bag, _ = write_bag(r, tmp / f"bag_{fmt}_{recorder or 'raw'}".replace(";", "_"))
    out = tmp / f"out_{fmt}_{recorder or 'raw'}".replace(";", "_")
    report = run_ingest(bag, out, {})
    return bag, out, report


@pytest.fixture(scope="module")
def twin(rec, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("twin")
    return {fmt: _ingest(rec, tmp, None, fmt)[1] for fmt in ("ros1", "mcap")}


def _frames(out, stream="d435i_color"):
    return read_frames(IngestLayout(out), stream)


def _same_except(out, twin_out, streams):
    """Every intermediate but ``streams``' (frames, or an IMU table) and the report is the
    twin's, byte for byte."""
    for p in sorted(twin_out.rglob("*")):
        rel = p.relative_to(twin_out).as_posix()
        if p.is_file() and p.name != "report.json" and not any(
                rel.startswith((f"frames/{s}.", f"frames/recorded/{s}.", f"imu/{s}."))
                for s in streams):
            assert (out / rel).read_bytes() == p.read_bytes(), rel


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
@pytest.mark.parametrize("recorder, layout", [
    ("color=bgr8", "raw bgr8"), ("color=png", "compressed png (rgb8; png compressed bgr8)"),
    ("depth=32FC1", "raw 32FC1 (depth in metres)"),
    ("depth=png", "compressedDepth png 16UC1 (ROS 2 format string)"),
    ("depth=png_ros1", "compressedDepth png 16UC1 (ROS 1 format string)"),
    ("depth=rvl", "compressedDepth rvl 16UC1 (ROS 2 format string)")])
def test_lossless_layouts_give_the_raw_twins_arrays(rec, twin, tmp_path, fmt, recorder, layout):
    bag, out, report = _ingest(rec, tmp_path, recorder, fmt)
    stream = "d435i_color" if recorder.startswith("color") else "d435i_depth"
    assert np.array_equal(_frames(out, stream), _frames(twin[fmt], stream))
    (info,) = [r for r in report["topics"].values() if r["stream"] == stream
               and r["kind"] == "frames"]
    assert info["layout"] == layout
    assert inspect_bag(bag)["topics"][report["plan"]["frames"][stream]]["layout"] == layout
    _same_except(out, twin[fmt], [stream])
    if recorder == "depth=32FC1":  # metres stored as counts of the depth scale it names
        cam = json.loads((out / "camera_info" / "d435i_depth.json").read_text())
        assert cam["depth_scale_m"] == 0.001


def test_yuyv_colour_within_its_chroma_subsampling(rec, twin, tmp_path):
    _, out, report = _ingest(rec, tmp_path, "color=yuyv")
    a = _frames(out).astype(np.float64)
    b = _frames(twin["ros1"]).astype(np.float64)
    luma = np.array([0.299, 0.587, 0.114])
    assert np.percentile(np.abs(a @ luma - b @ luma), 99) <= 3.0  # luma is per pixel
    assert np.abs(a - b).mean() < 4.0  # chroma is shared by pixel pairs
    assert report["streams"]["frames"]["d435i_color"]["layout"] == "raw yuv422_yuy2 (YUYV 4:2:2)"


def test_jpeg_colour_within_its_compression(rec, twin, tmp_path):
    _, out, _ = _ingest(rec, tmp_path, "color=jpeg;jpeg_quality=95")
    a, b = _frames(out).astype(np.float64), _frames(twin["ros1"]).astype(np.float64)
    psnr = 10 * np.log10(255.0 ** 2 / np.mean((a - b) ** 2))
    assert a.shape == b.shape and psnr > 30


def test_aligned_depth_to_color(rec, twin, tmp_path):
    _, out, report = _ingest(rec, tmp_path, "aligned_depth=true")
    got = _frames(out, "d435i_aligned_depth")
    color = rec.cameras["d435i_color"]
    T = invert_transform(rec.T_rig_sensor["d435i_color"]) @ rec.T_rig_sensor["d435i_depth"]  # noqa: N806
    want = np.stack([aligned_depth(d, rec.cameras["d435i_depth"], color, T)
                     for d in rec.frames["d435i_depth"].images])
    assert got.shape == (len(want), color.height, color.width) and np.array_equal(got, want)
    assert (got > 0).mean() > 0.3  # the depth camera covers most of the colour view
    info = json.loads((out / "camera_info" / "d435i_aligned_depth.json").read_text())
    assert info["width"] == color.width and np.allclose(info["K"], color.K)
    assert info["depth_scale_m"] == 0.001
    _same_except(out, twin["ros1"], ["d435i_aligned_depth"])
    assert "d435i_aligned_depth" in report["streams"]["frames"]


def test_split_gyro_and_accel_at_their_own_rates(rec, twin, tmp_path):
    _, out, report = _ingest(rec, tmp_path, "imu=split;accel_every=3")
    a = pq.read_table(out / "imu" / "d435i_imu.parquet").to_pydict()
    b = pq.read_table(twin["ros1"] / "imu" / "d435i_imu.parquet").to_pydict()
    n = len(a["t"])
    assert a["t"] == b["t"][:n] and a["gx"] == b["gx"][:n] and a["t_record"] == b["t_record"][:n]
    at = np.isin(b["t"][:n], b["t"][::3])  # at the accel stamps the merge is exact
    assert np.allclose(np.asarray(a["ax"])[at], np.asarray(b["ax"][:n])[at])
    info = report["streams"]["imu"]["d435i_imu"]
    assert info["layout"].startswith("separate gyro (200.0 Hz) and accel (66.667 Hz)")
    _same_except(out, twin["ros1"], ["d435i_imu"])  # its table compared above


def test_rvl_codec_against_a_hand_coded_image():
    # zeros 2, non-zeros 2, values 5 (zigzag 10: 2 | more, 1) and 7 (delta 2: zigzag 4)
    words = struct.pack("<I", 0x22A14000)
    body = struct.pack("<II", 4, 1) + words
    assert decode_rvl(body).tolist() == [[0, 0, 5, 7]]
    assert rvl_encode(np.array([[0, 0, 5, 7]], np.uint16)) == words
    with pytest.raises(ImageDecodeError, match="cut short"):
        decode_rvl(struct.pack("<II", 40, 1) + words)
