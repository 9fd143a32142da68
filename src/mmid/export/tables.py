"""Events, triggers, IMU and frame timestamps into the reference clock, as the release's Parquet.

Fixed writer settings: the same table always gives the same bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mmid.errors import ExportInputError, ReleaseIncomplete
from mmid.export.publish import link_or_copy
from mmid.formats import arrow
from mmid.formats import release_layout as layout
from mmid.formats.clock_mapping import ClockMap
from mmid.formats.files import dumps_json, read_json
from mmid.formats.frame_rows import has_frames, open_frames, write_stack
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.release_layout import (
    EVENT_SCHEMA,
    FRAME_SCHEMA,
    IMU_COLUMNS,
    IMU_SCHEMA,
    RECORDED_FRAME_SCHEMA,
    TRIGGER_SCHEMA,
)
from mmid.progress import Progress

INDEX_STEP_US = 1000

# Delta-coded events: times are sorted and x, y, p small, so the pages zstd gets are a
# third smaller and export's event pass takes half the CPU of plain pages (measured on the
# EVK4 at 2.65M events/s). DELTA_BINARY_PACKED is in every Parquet reader since format 2.0;
# BYTE_STREAM_SPLIT is not read for integers by some.
EVENT_ENCODING = {name: "DELTA_BINARY_PACKED" for name in EVENT_SCHEMA.names}


def ms_index(t: np.ndarray, t0_us: int, step_us: int = INDEX_STEP_US) -> np.ndarray:
    """``index[k]`` = first row with ``t >= t0_us + k*step_us``, plus a final end sentinel."""
    if t.size == 0:
        return np.zeros(1, dtype=np.int64)
    k = (int(t[-1]) - t0_us) // step_us + 1
    edges = t0_us + np.arange(k, dtype=np.int64) * step_us
    return np.append(np.searchsorted(t, edges, side="left"), t.size).astype(np.int64)


def normalize_polarity(p: np.ndarray) -> np.ndarray:
    """0/1, -1/+1 or bool polarity to the release's uint8 1 = ON, 0 = OFF."""
    return (np.asarray(p) > 0).astype(np.uint8)


def parquet_writer(path: Path, schema: pa.Schema, options: dict,
                   encoding: dict[str, str] | None = None) -> pq.ParquetWriter:
    return pq.ParquetWriter(path, schema, compression="zstd",
                            compression_level=int(options["zstd_level"]),
                            use_dictionary=False, write_statistics=True, version="2.6",
                            column_encoding=encoding)


def write_table(path: Path, table: pa.Table, options: dict) -> None:
    with parquet_writer(path, table.schema, options) as w:
        w.write_table(table, row_group_size=int(options["events_row_group"]))


def export_events(ingest: IngestLayout, cam: str, rec_dir: Path, clock: ClockMap,
                  options: dict) -> dict:
    """Stream one camera's events into the reference clock; returns its json description.

    Writes the camera's event table and millisecond index into the recording folder
    ``rec_dir``; the description (also ``events/{cam}.json``) takes the sensor size from the
    ingested stream's metadata, where there is one.
    """
    src, meta_src = ingest.events(cam), ingest.event_meta(cam)
    dst = rec_dir / layout.event_table(cam)
    info = read_json(meta_src) if meta_src.exists() else {}
    # pre_buffer off: with it, iter_batches keeps every row group's bytes it read ahead until
    # the file is closed (278 MB of a 300-s recording's DAVIS events), so the memory of a
    # stream meant to be flat grew with the recording's length
    pf = pq.ParquetFile(src, pre_buffer=False)
    missing = {"t", "x", "y", "p"} - set(pf.schema_arrow.names)
    if missing:
        raise ExportInputError(f"{src}: event columns missing: {sorted(missing)}")
    total = pf.metadata.num_rows
    prog = Progress(f"export {src.name}", total)
    index_parts: list[np.ndarray] = []
    t0 = None
    next_edge = 0
    last_t = None
    rows = 0
    t_first = t_last = 0
    with parquet_writer(dst, EVENT_SCHEMA, options, EVENT_ENCODING) as w:
        for batch in pf.iter_batches(batch_size=int(options["events_row_group"]),
                                     columns=["t", "x", "y", "p"]):
            t = clock.to_ref(arrow.to_numpy(batch.column("t")))
            n = t.size
            if n == 0:
                continue
            bad = np.flatnonzero(np.diff(t) < 0)
            if bad.size or (last_t is not None and t[0] < last_t):
                row = rows + (int(bad[0]) + 1 if bad.size else 0)
                raise ExportInputError(f"{src}: events not sorted by time at row {row}")
            if t0 is None:
                t0 = (int(t[0]) // INDEX_STEP_US) * INDEX_STEP_US
                t_first = int(t[0])
            # Index edges that fall at or before this batch's last event are resolved here.
            k_hi = (int(t[-1]) - t0) // INDEX_STEP_US + 1
            edges = t0 + np.arange(next_edge, k_hi, dtype=np.int64) * INDEX_STEP_US
            index_parts.append(rows + np.searchsorted(t, edges, side="left"))
            next_edge = k_hi
            last_t = t_last = int(t[-1])
            table = arrow.table({
                "t": t,
                "x": arrow.to_numpy(batch.column("x")),
                "y": arrow.to_numpy(batch.column("y")),
                "p": normalize_polarity(arrow.to_numpy(batch.column("p"))),
            }, EVENT_SCHEMA)
            w.write_table(table, row_group_size=int(options["events_row_group"]))
            rows += n
            prog.update(n)
    prog.close()
    index_parts.append(np.array([rows], dtype=np.int64))
    index = np.concatenate(index_parts).astype(np.int64)
    with open(rec_dir / layout.event_index(cam), "wb") as f:
        np.lib.format.write_array(f, index, allow_pickle=False)
    desc = {"width": info.get("width"), "height": info.get("height"), "count": rows,
            "t0_us": t_first, "t1_us": t_last, "index_t0_us": t0 if t0 is not None else 0,
            "index_step_us": INDEX_STEP_US, "time_base": "reference clock (d435i), microseconds",
            "polarity": "uint8, 1 = ON, 0 = OFF"}
    (rec_dir / layout.event_meta(cam)).write_text(dumps_json(desc))
    return desc


def export_triggers(src: Path, dst: Path, clock: ClockMap, options: dict) -> int:
    table = arrow.read_parquet(src)
    out = arrow.table({"t": clock.to_ref(arrow.to_numpy(table.column("t"))),
                       "p": normalize_polarity(arrow.to_numpy(table.column("p"))),
                       "id": arrow.to_numpy(table.column("id"))}, TRIGGER_SCHEMA)
    write_table(dst, out, options)
    return out.num_rows


def export_imu(src: Path, dst: Path, clock: ClockMap, options: dict) -> int:
    table = arrow.read_parquet(src)
    missing = {"t", *IMU_COLUMNS} - set(table.column_names)
    if missing:
        raise ExportInputError(f"{src}: IMU columns missing: {sorted(missing)}")
    cols = {"t": clock.to_ref(arrow.to_numpy(table.column("t")))}
    for c in IMU_COLUMNS:
        cols[c] = arrow.to_numpy(table.column(c))
    write_table(dst, arrow.table(cols, IMU_SCHEMA), options)
    return table.num_rows


def export_frames(ingest: IngestLayout, stream: str, rec_dir: Path, clock: ClockMap,
                  options: dict) -> dict:
    """Frames (linked), their timestamps in the reference clock, intrinsics.

    A stream recorded compressed goes out as its messages' bytes (``frames/recorded/``) where
    ``options["frames_as_recorded"]``, else as the decoded stack (``frames/{stream}.npy``).
    Writes the stream's files of the recording folder ``rec_dir``; returns its description.
    """
    index = ingest.frame_index(stream)
    if not index.exists() or not has_frames(ingest, stream):
        raise ReleaseIncomplete(f"{ingest.root}: frame stream {stream!r} is configured but "
                                f"missing ({index.name} or its frames)")
    table = arrow.read_parquet(index)
    recorded = ingest.recorded_frames(stream)
    with open_frames(ingest, stream) as frames:
        shape, dtype = frames.shape, frames.dtype
        if table.num_rows != shape[0]:
            raise ExportInputError(f"{index}: {table.num_rows} rows but {frames.path.name} "
                                   f"holds {shape[0]} frames")
        as_recorded = bool(options["frames_as_recorded"]) and recorded.exists()
        if not as_recorded and not ingest.frames(stream).exists():
            # kept as recorded only (ingest's keep_decoded_frames: false): decoded here
            (rec_dir / layout.frame_stack(stream)).parent.mkdir(parents=True, exist_ok=True)
            write_stack(frames, rec_dir / layout.frame_stack(stream))
    t = clock.to_ref(arrow.to_numpy(table.column("t")))
    idx = arrow.to_numpy(table.column("index"))
    write_table(rec_dir / layout.frame_table(stream),
                arrow.table({"index": idx, "t": t}, FRAME_SCHEMA), options)
    if as_recorded:
        check_recorded(recorded, shape[0])
        (rec_dir / layout.recorded_frames(stream)).parent.mkdir(parents=True, exist_ok=True)
        link_or_copy(recorded, rec_dir / layout.recorded_frames(stream))
    elif ingest.frames(stream).exists():
        link_or_copy(ingest.frames(stream), rec_dir / layout.frame_stack(stream))
    info_path = ingest.camera_info(stream)
    info = read_json(info_path) if info_path.exists() else {}
    desc = {"stream": stream, "count": int(shape[0]), "shape": list(shape[1:]),
            "dtype": str(dtype),
            "stored": (f"as recorded: {layout.recorded_frames(stream)} (each message's format "
                       "and data; decoded, the frames are shape x dtype)") if as_recorded
            else f"decoded: {layout.frame_stack(stream)}",
            "camera_info": info,
            "time_base": "reference clock (d435i), microseconds (header stamp)"}
    (rec_dir / layout.frame_meta(stream)).write_text(dumps_json(desc))
    return desc


def check_recorded(path: Path, count: int) -> None:
    """A recorded-frames table holds ``count`` frames, indexed 0..count-1 in order."""
    pf = pq.ParquetFile(path)
    if pf.schema_arrow != RECORDED_FRAME_SCHEMA:
        raise ExportInputError(f"{path}: schema {pf.schema_arrow} is not the recorded frames' "
                               f"{RECORDED_FRAME_SCHEMA}")
    idx = arrow.to_numpy(pq.read_table(path, columns=["index"]).column(0))
    if idx.size != count or not np.array_equal(idx, np.arange(count)):
        raise ExportInputError(f"{path}: {idx.size} recorded frames, indexed otherwise than the "
                               f"{count} decoded ones")
