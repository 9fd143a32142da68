"""A compressed stream's frames read back decoded from its recorded table are the frames the
decoded stack holds, bit for bit; a damaged or missing table is refused, naming it."""

from __future__ import annotations

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers.ingest_bags import header, store, write_bag

from mmid.errors import IntermediateCorrupt, IntermediateMissing
from mmid.formats.frame_rows import RecordedRows, has_frames, open_frames, read_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.npy import NpyRows
from mmid.formats.release_layout import RECORDED_FRAME_SCHEMA
from mmid.ingest import run_ingest

N = 40  # more than a row group of the recorded table (32)


def _compressed_bag(path, fmt="ros1"):
    ts = store(fmt != "ros1")
    ci = ts.types["sensor_msgs/msg/CompressedImage"]
    rng = np.random.default_rng(3)
    msgs = []
    for i in range(N):
        rgb = cv2.GaussianBlur(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), (5, 5), 0)
        depth = (rng.integers(300, 9000, (24, 32))).astype(np.uint16)
        jpg = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])[1].ravel()
        png = np.concatenate([np.zeros(12, np.uint8), cv2.imencode(".png", depth)[1].ravel()])
        stamp = 1_000_000 + i * 33_333
        msgs.append(("/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage",
                     stamp * 1000, ci(header=header(ts, stamp), format="rgb8; jpeg compressed bgr8",
                                      data=jpg)))
        msgs.append(("/camera/depth/image_rect_raw/compressedDepth",
                     "sensor_msgs/msg/CompressedImage", stamp * 1000 + 1,
                     ci(header=header(ts, stamp), format="16UC1; compressedDepth png", data=png)))
    return write_bag(path, fmt, msgs)


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_recorded_frames_read_back_as_the_decoded_stack(tmp_path, fmt):
    bag = _compressed_bag(tmp_path / ("c.bag" if fmt == "ros1" else "c"), fmt)
    run_ingest(bag, tmp_path / "lean", {})
    run_ingest(bag, tmp_path / "full", {"keep_decoded_frames": True})
    lean, full = IngestLayout(tmp_path / "lean"), IngestLayout(tmp_path / "full")
    for stream in ("d435i_color", "d435i_depth"):
        assert not lean.frames(stream).exists() and full.frames(stream).exists()
        assert has_frames(lean, stream)
        assert lean.recorded_frames(stream).read_bytes() == \
            full.recorded_frames(stream).read_bytes()
        stack = np.load(full.frames(stream))
        assert stack.shape[0] == N
        with open_frames(lean, stream) as rows:
            assert isinstance(rows, RecordedRows)
            assert rows.shape == stack.shape and rows.dtype == stack.dtype
            # random access across row groups, into a buffer and fresh
            buf = np.empty(rows.shape[1:], rows.dtype)
            for i in (39, 0, 33, 31, 32):
                assert np.array_equal(rows.row(i, buf), stack[i])
                assert np.array_equal(rows.row(i), stack[i])
        assert np.array_equal(read_frames(lean, stream), stack)
        with open_frames(full, stream) as rows:
            assert isinstance(rows, NpyRows)


def _table(path, index, data):
    pq.write_table(pa.table({"index": index, "format": ["rgb8; jpeg compressed bgr8"] * len(data),
                             "data": data}, RECORDED_FRAME_SCHEMA), path, row_group_size=2)


def test_a_damaged_or_missing_recorded_table_is_refused_naming_it(tmp_path):
    img = np.full((8, 8, 3), 100, np.uint8)
    jpg = cv2.imencode(".jpg", img)[1].tobytes()
    layout = IngestLayout(tmp_path)
    path = layout.recorded_frames("d435i_color")
    path.parent.mkdir(parents=True)
    with pytest.raises(IntermediateMissing, match="d435i_color"):
        open_frames(layout, "d435i_color")
    assert not has_frames(layout, "d435i_color")
    _table(path, [0, 1, 3], [jpg, jpg, jpg])  # a frame lost between row groups
    rows = open_frames(layout, "d435i_color")
    assert np.array_equal(rows.row(1), rows.row(0))
    with pytest.raises(IntermediateCorrupt, match=f"{path}: row group 1"):
        rows.row(2)
    with pytest.raises(IndexError):
        rows.row(3)
    _table(path, [0, 1], [jpg, jpg[:-40]])  # cut short
    with pytest.raises(IntermediateCorrupt, match=f"{path}: frame 1"):
        open_frames(layout, "d435i_color").row(1)
    big = cv2.imencode(".jpg", np.zeros((16, 8, 3), np.uint8))[1].tobytes()
    _table(path, [0, 1], [jpg, big])  # another size than frame 0's
    with pytest.raises(IntermediateCorrupt, match="frame 1 decodes to"):
        open_frames(layout, "d435i_color").row(1)
    pq.write_table(pa.table({"index": [0]}), path)
    with pytest.raises(IntermediateCorrupt, match="schema"):
        open_frames(layout, "d435i_color")
    path.write_bytes(b"not parquet")
    with pytest.raises(IntermediateCorrupt, match=str(path)):
        open_frames(layout, "d435i_color")


def test_frame_indices_past_the_frames_raise_the_callers_error_and_minus_one_is_none(tmp_path):
    from mmid.errors import CalibrationInputError
    from mmid.formats.frame_rows import check_frame_indices
    from mmid.formats.npy import NpyRows

    path = tmp_path / "davis.npy"
    np.save(path, np.zeros((3, 2, 2), np.uint8))
    with NpyRows(path) as rows:
        check_frame_indices(rows, np.array([-1, 0, 2]), "davis", CalibrationInputError)
        with pytest.raises(CalibrationInputError, match="davis holds 3 frames, the ingest's "
                           r"stamps name frame 5 \(2 past the end\)"):
            check_frame_indices(rows, np.array([0, 3, 5]), "davis", CalibrationInputError)
