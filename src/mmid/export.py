"""Export: one recording's intermediates into its final, version-independent release folder.

``work/{rec}/export/`` holds everything the release publishes for the recording, with every
timestamp mapped into the reference clock (the D435i's):

- ``events/{cam}.parquet`` (t, x, y, p) with a millisecond-to-row index, ``imu/{imu}.parquet``,
  ``frames/{stream}.npy`` + ``.parquet`` + ``.json`` (native streams);
- ``samples/{cam}.parquet`` (the sample index) and ``samples/{cam}/{i:06d}.npz`` (one small zip
  per sample holding reprojected depth, reprojected RGB and every representation: the render
  stage's files, hard-linked);
- ``sync.json``, ``calibration.json``, ``ingest_report.json`` (evidence), ``meta.json``;
- ``files.json``: size, sha256 and rows or shape of every other file, so release-wide
  aggregates never have to rehash the data.

The dataset card (``mmid.release``) documents every file's schema.
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from mmid.errors import ReleaseError
from mmid.formats import arrow
from mmid.formats.files import atomic_path, dumps_json, read_json, sha256_file, write_json
from mmid.progress import Progress
from mmid.render import SAMPLE_DEFAULTS, sample_options
from mmid.represent import REPRESENTATIONS

log = logging.getLogger(__name__)

FRAME_STREAMS = ("d435i_color", "d435i_depth", "davis")
INDEX_STEP_US = 1000
# Which clock stamps each stream (names from docs/ARCHITECTURE.md).
CLOCK_OF = {"d435i_color": "d435i", "d435i_depth": "d435i", "d435i_imu": "d435i",
            "davis": "davis", "davis_imu": "davis", "evk4": "evk4"}
IMU_COLUMNS = ("gx", "gy", "gz", "ax", "ay", "az")

DEFAULT_OPTIONS: dict = {
    **SAMPLE_DEFAULTS,  # what a sample file holds: the render stage writes them
    "frames": list(FRAME_STREAMS),
    "imu": True,
    "events": True,
    "events_row_group": 1 << 20,
    "zstd_level": 3,
}

# Events never hold nulls: required fields spare the writer and every reader the definition
# levels (a sixth of export's time for the events).
EVENT_SCHEMA = pa.schema([pa.field(k, ty, nullable=False) for k, ty in
                          (("t", pa.int64()), ("x", pa.uint16()), ("y", pa.uint16()),
                           ("p", pa.uint8()))])
TRIGGER_SCHEMA = pa.schema([("t", pa.int64()), ("p", pa.uint8()), ("id", pa.uint8())])
IMU_SCHEMA = pa.schema([("t", pa.int64())] + [(c, pa.float64()) for c in IMU_COLUMNS])
FRAME_SCHEMA = pa.schema([("index", pa.int64()), ("t", pa.int64())])
SAMPLE_SCHEMA = pa.schema([("sample", pa.int64()), ("t_ref", pa.int64()),
                           ("depth_frame", pa.int64()), ("rgb_frame", pa.int64()),
                           ("valid_fraction", pa.float64()), ("file", pa.string())])


# ---------------------------------------------------------------- clocks

def load_clocks(sync_json: Path) -> dict:
    """Clock maps per clock name (the sync stage's own ClockMap, so export agrees with it)."""
    from mmid.sync import load_sync

    return load_sync(sync_json)


def _clock(clocks: dict, stream: str, source: Path):
    name = CLOCK_OF.get(stream)
    if name is None:
        raise ReleaseError(f"{source}: unknown stream {stream!r} (no clock assigned)")
    if name not in clocks:
        raise ReleaseError(f"{source}: stream {stream!r} needs clock {name!r}, "
                           "which the sync result does not map")
    return clocks[name]


# ---------------------------------------------------------------- pure helpers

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


def _files_under(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file())


def raw_digest(path: Path, cache_dir: Path | None = None) -> dict:
    """Size and sha256 of a raw recording (a file, or a bag directory), cached by stat.

    A directory's sha256 is that of its ``sha256sum``-style listing (``<hex>  <relpath>``
    lines, sorted). The cache is keyed by path, size, mtime and inode, so touching a bag costs
    one rehash and gives the same digest; the raw file is only ever opened for reading.
    """
    path = Path(path)
    if not path.exists():
        raise ReleaseError(f"{path}: raw recording not found")
    files = [path] if path.is_file() else _files_under(path)
    sig = [[str(f.relative_to(path)) if f != path else "", f.stat().st_size,
            f.stat().st_mtime_ns, f.stat().st_ino] for f in files]
    cache = None
    if cache_dir is not None:
        key = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:24]
        cache = Path(cache_dir) / f"{key}.json"
        if cache.exists():
            doc = read_json(cache)
            if doc.get("sig") == sig:
                return {"size": doc["size"], "sha256": doc["sha256"]}
    size = sum(s[1] for s in sig)
    if path.is_file():
        digest = sha256_file(path)
    else:
        listing = "".join(f"{sha256_file(f)}  {f.relative_to(path).as_posix()}\n"
                          for f in files)
        digest = hashlib.sha256(listing.encode()).hexdigest()
    if cache is not None:
        write_json(cache, {"path": str(path), "sig": sig, "size": size, "sha256": digest})
    return {"size": size, "sha256": digest}


def describe_file(path: Path, rel: str) -> dict:
    """size, sha256 and rows (Parquet) or shape/dtype (.npy) or members (.npz) of one file."""
    entry: dict = {"size": path.stat().st_size, "sha256": sha256_file(path)}
    if rel.endswith(".parquet"):
        entry["rows"] = pq.ParquetFile(path).metadata.num_rows
    elif rel.endswith(".npy"):
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
        entry["shape"], entry["dtype"] = list(arr.shape), str(arr.dtype)
    elif rel.endswith(".npz"):
        with np.load(path, allow_pickle=False) as z:
            entry["members"] = {}
            for name in z.files:
                with z.zip.open(f"{name}.npy") as f:
                    version = np.lib.format.read_magic(f)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read(f)
                entry["members"][name] = f"{dtype}{list(shape)}"
    return entry


# ---------------------------------------------------------------- writers

def _parquet_writer(path: Path, schema: pa.Schema, options: dict,
                    encoding: dict[str, str] | None = None) -> pq.ParquetWriter:
    # Fixed writer settings: the same table always gives the same bytes.
    return pq.ParquetWriter(path, schema, compression="zstd",
                            compression_level=int(options["zstd_level"]),
                            use_dictionary=False, write_statistics=True, version="2.6",
                            column_encoding=encoding)


# Delta-coded events: times are sorted and x, y, p small, so the pages zstd gets are a
# third smaller and export's event pass takes half the CPU of plain pages (measured on the
# EVK4 at 2.65M events/s). DELTA_BINARY_PACKED is in every Parquet reader since format 2.0;
# BYTE_STREAM_SPLIT is not read for integers by some.
EVENT_ENCODING = {name: "DELTA_BINARY_PACKED" for name in EVENT_SCHEMA.names}


def _write_table(path: Path, table: pa.Table, options: dict) -> None:
    with _parquet_writer(path, table.schema, options) as w:
        w.write_table(table, row_group_size=int(options["events_row_group"]))


def export_events(src: Path, dst: Path, clock, options: dict) -> dict:
    """Stream one camera's events into the reference clock; returns its json description."""
    meta_src = src.with_suffix(".json")
    info = read_json(meta_src) if meta_src.exists() else {}
    pf = pq.ParquetFile(src)
    missing = {"t", "x", "y", "p"} - set(pf.schema_arrow.names)
    if missing:
        raise ReleaseError(f"{src}: event columns missing: {sorted(missing)}")
    total = pf.metadata.num_rows
    prog = Progress(f"export {src.name}", total)
    index_parts: list[np.ndarray] = []
    t0 = None
    next_edge = 0
    last_t = None
    rows = 0
    t_first = t_last = 0
    with _parquet_writer(dst, EVENT_SCHEMA, options, EVENT_ENCODING) as w:
        for batch in pf.iter_batches(batch_size=int(options["events_row_group"]),
                                     columns=["t", "x", "y", "p"]):
            t = clock.to_ref(arrow.to_numpy(batch.column("t")))
            n = t.size
            if n == 0:
                continue
            bad = np.flatnonzero(np.diff(t) < 0)
            if bad.size or (last_t is not None and t[0] < last_t):
                row = rows + (int(bad[0]) + 1 if bad.size else 0)
                raise ReleaseError(f"{src}: events not sorted by time at row {row}")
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
    with open(dst.with_suffix(".index.npy"), "wb") as f:
        np.lib.format.write_array(f, index, allow_pickle=False)
    return {"width": info.get("width"), "height": info.get("height"), "count": rows,
            "t0_us": t_first, "t1_us": t_last, "index_t0_us": t0 if t0 is not None else 0,
            "index_step_us": INDEX_STEP_US, "time_base": "reference clock (d435i), microseconds",
            "polarity": "uint8, 1 = ON, 0 = OFF"}


def export_triggers(src: Path, dst: Path, clock, options: dict) -> int:
    table = arrow.read_parquet(src)
    out = arrow.table({"t": clock.to_ref(arrow.to_numpy(table.column("t"))),
                       "p": normalize_polarity(arrow.to_numpy(table.column("p"))),
                       "id": arrow.to_numpy(table.column("id"))}, TRIGGER_SCHEMA)
    _write_table(dst, out, options)
    return out.num_rows


def export_imu(src: Path, dst: Path, clock, options: dict) -> int:
    table = arrow.read_parquet(src)
    missing = {"t", *IMU_COLUMNS} - set(table.column_names)
    if missing:
        raise ReleaseError(f"{src}: IMU columns missing: {sorted(missing)}")
    cols = {"t": clock.to_ref(arrow.to_numpy(table.column("t")))}
    for c in IMU_COLUMNS:
        cols[c] = arrow.to_numpy(table.column(c))
    _write_table(dst, arrow.table(cols, IMU_SCHEMA), options)
    return table.num_rows


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def export_frames(ingest_dir: Path, stream: str, out: Path, clock, options: dict) -> dict:
    """Frames as recorded (linked), their timestamps in the reference clock, intrinsics."""
    npy = ingest_dir / "frames" / f"{stream}.npy"
    index = ingest_dir / "frames" / f"{stream}.parquet"
    for p in (npy, index):
        if not p.exists():
            raise ReleaseError(f"{p}: frame stream {stream!r} is configured but missing")
    frames = np.load(npy, mmap_mode="r", allow_pickle=False)
    table = arrow.read_parquet(index)
    if table.num_rows != frames.shape[0]:
        raise ReleaseError(f"{index}: {table.num_rows} rows but {npy.name} holds "
                           f"{frames.shape[0]} frames")
    t = clock.to_ref(arrow.to_numpy(table.column("t")))
    idx = arrow.to_numpy(table.column("index"))
    _write_table(out / f"{stream}.parquet", arrow.table({"index": idx, "t": t}, FRAME_SCHEMA),
                 options)
    _link_or_copy(npy, out / f"{stream}.npy")
    info_path = ingest_dir / "camera_info" / f"{stream}.json"
    info = read_json(info_path) if info_path.exists() else {}
    desc = {"stream": stream, "count": int(frames.shape[0]), "shape": list(frames.shape[1:]),
            "dtype": str(frames.dtype), "camera_info": info,
            "time_base": "reference clock (d435i), microseconds (header stamp)"}
    (out / f"{stream}.json").write_text(dumps_json(desc))
    return desc


def export_samples(cam: str, aligned: Path, render: Path, out: Path, calib: dict,
                   options: dict) -> tuple[dict, dict[str, dict]]:
    """The render stage's sample files, hard-linked in; their index as Parquet.

    Returns the camera's description and the sample files' files.json entries (by path
    relative to the recording folder), as render computed them while writing.
    """
    samples_pq = aligned / "samples.parquet"
    if not samples_pq.exists():
        raise ReleaseError(f"{samples_pq}: aligned samples missing for camera {cam!r}")
    table = arrow.read_parquet(samples_pq)
    n = table.num_rows
    meta_path, files_path = render / "meta.json", render / "files.json"
    for path in (meta_path, files_path):
        if not path.exists():
            raise ReleaseError(f"{path}: missing (the render stage's sample files of {cam!r})")
    meta = read_json(meta_path)
    want = {k: options[k] for k in SAMPLE_DEFAULTS}
    if meta.get("sample_options") != sample_options(want, list(want["representations"])):
        raise ReleaseError(f"{render}: rendered with sample options "
                           f"{meta.get('sample_options')}, the export's are {want}: "
                           "render again with these export options")
    if meta.get("aligned_index_sha256") not in (None, sha256_file(samples_pq)):
        raise ReleaseError(f"{render}: rendered from other aligned samples than {samples_pq} "
                           "(reprojected again since): render again")
    rendered = read_json(files_path)
    names = [f"{i:06d}.npz" for i in range(n)]
    if set(rendered) != set(names):
        raise ReleaseError(f"{files_path}: lists {len(rendered)} sample files, {samples_pq} "
                           f"lists {n} samples")
    sample_dir = out / cam
    sample_dir.mkdir(parents=True)
    entries: dict[str, dict] = {}
    for name in names:
        src = render / name
        if not src.is_file() or src.stat().st_size != rendered[name]["size"]:
            raise ReleaseError(f"{src}: missing or not the size {files_path} records")
        _link_or_copy(src, sample_dir / name)
        entries[f"samples/{cam}/{name}"] = rendered[name]
    index = arrow.table({
        **{c: arrow.to_numpy(table.column(c))
           for c in ("sample", "t_ref", "depth_frame", "rgb_frame", "valid_fraction")},
        "file": arrow.strings([f"samples/{cam}/{name}" for name in names]),
    }, SAMPLE_SCHEMA)
    _write_table(out / f"{cam}.parquet", index, options)
    desc = {"camera": cam, "count": n, "members": meta["members"],
            "deflated": meta["sample_options"]["deflate"],
            "camera_model": {k: calib[k] for k in ("width", "height", "K", "D")
                             if k in calib},
            "T_cam_ref": calib.get("T_cam_ref"),
            "render": render_description(meta, options["representations"]),
            "time_base": "t_ref: window end, reference clock (d435i), microseconds"}
    (out / f"{cam}.json").write_text(dumps_json(desc))
    return desc, entries


def render_description(meta: dict, representations: list[str]) -> dict:
    """The render stage's meta.json as released: parameters and conventions.

    Its per-sample ``t_end_us`` are in the camera's clock (the release keeps only reference
    time; they are ``to_sensor(t_ref)``); members and sample options are described beside it,
    and the aligned index's checksum concerns work/ files only.
    """
    out = {k: v for k, v in meta.items()
           if k not in ("t_end_us", "representations", "events_read", "samples", "members",
                        "sample_options", "aligned_index_sha256")}
    reps = meta.get("representations") or {}
    out["representation_conventions"] = {name: reps[name].get("convention")
                                         for name in representations
                                         if isinstance(reps.get(name), dict)}
    return out


def _options(options: dict) -> dict:
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    unknown = set(opts["representations"]) - set(REPRESENTATIONS)
    if unknown:
        raise ReleaseError(f"export.representations: unknown {sorted(unknown)}")
    return opts


# ---------------------------------------------------------------- entry point

def export_recording(rec_id: str, row: dict, ingest_dir: Path, sync_json: Path,
                     calib_json: Path, aligned_dir: Path, render_dir: Path, bag: Path,
                     out_dir: Path, options: dict, cameras: list[str]) -> dict:
    """Write ``out_dir`` (the recording's release folder) from its intermediates.

    ``aligned_dir``/``render_dir`` hold one sub-folder per camera. Returns the recording's
    metadata (also written as ``meta.json``). The folder appears in one rename on success.
    """
    ingest_dir, sync_json, calib_json = Path(ingest_dir), Path(sync_json), Path(calib_json)
    aligned_dir, render_dir, bag, out_dir = (Path(aligned_dir), Path(render_dir), Path(bag),
                                             Path(out_dir))
    opts = _options(options)
    clocks = load_clocks(sync_json)
    sync_doc = read_json(sync_json)
    calib_doc = read_json(calib_json)
    raw = raw_digest(bag, opts.get("digest_cache"))
    _remove_stale_temporaries(out_dir)
    with atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        counts: dict = {"events": {}, "imu": {}, "frames": {}, "samples": {}, "triggers": {}}
        if opts["events"]:
            (tmp / "events").mkdir()
            for cam in cameras:
                src = ingest_dir / "events" / f"{cam}.parquet"
                if not src.exists():
                    raise ReleaseError(f"{src}: events of camera {cam!r} missing ({rec_id})")
                desc = export_events(src, tmp / "events" / f"{cam}.parquet",
                                     _clock(clocks, cam, sync_json), opts)
                (tmp / "events" / f"{cam}.json").write_text(dumps_json(desc))
                counts["events"][cam] = desc["count"]
                trig = ingest_dir / "events" / f"{cam}_trigger.parquet"
                if trig.exists():
                    counts["triggers"][cam] = export_triggers(
                        trig, tmp / "events" / f"{cam}_trigger.parquet",
                        _clock(clocks, cam, sync_json), opts)
        if opts["imu"]:
            imu_files = sorted((ingest_dir / "imu").glob("*.parquet"))
            if imu_files:
                (tmp / "imu").mkdir()
            for src in imu_files:
                counts["imu"][src.stem] = export_imu(
                    src, tmp / "imu" / src.name, _clock(clocks, src.stem, src), opts)
        if opts["frames"]:
            (tmp / "frames").mkdir()
            for stream in opts["frames"]:
                desc = export_frames(ingest_dir, stream, tmp / "frames",
                                     _clock(clocks, stream, sync_json), opts)
                counts["frames"][stream] = desc["count"]
        (tmp / "samples").mkdir()
        described: dict[str, dict] = {}  # files.json entries made while writing
        for cam in cameras:
            cam_calib = (calib_doc.get("cameras") or calib_doc).get(cam)
            if cam_calib is None:
                raise ReleaseError(f"{calib_json}: no calibration for camera {cam!r}")
            desc, entries = export_samples(cam, aligned_dir / cam, render_dir / cam,
                                           tmp / "samples", cam_calib, opts)
            counts["samples"][cam] = desc["count"]
            described.update(entries)
        (tmp / "sync.json").write_text(dumps_json(sync_doc))
        (tmp / "calibration.json").write_text(dumps_json(calib_doc))
        report = ingest_dir / "report.json"
        if report.exists():
            (tmp / "ingest_report.json").write_text(dumps_json(read_json(report)))
        meta = recording_meta(rec_id, row, sync_doc, raw, bag, counts, opts, cameras)
        (tmp / "meta.json").write_text(dumps_json(meta))
        files = {}
        for p in _files_under(tmp):
            rel = p.relative_to(tmp).as_posix()
            files[rel] = described.get(rel) or describe_file(p, rel)
        (tmp / "files.json").write_text(dumps_json(files))
    log.info("exported %s: %d files into %s", rec_id, len(files) + 1, out_dir)
    return meta


def recording_meta(rec_id: str, row: dict, sync_doc: dict, raw: dict, bag: Path,
                   counts: dict, opts: dict, cameras: list[str]) -> dict:
    """The recording's metadata: sheet row (no release-wide values), clocks, raw digest."""
    clocks = {}
    for name, c in (sync_doc.get("clocks") or {}).items():
        clocks[name] = {"offset_us": c.get("offset_us"), "drift": c.get("drift"),
                        "method": c.get("method"), "override": bool(c.get("override", False))}
    overrides = {k: v for k, v in row.items() if k.endswith("_offset_us") and v not in (None, "")}
    return {
        "id": rec_id,
        "row": {k: v for k, v in sorted(row.items()) if k != "split"},
        "environment": row.get("environment"),
        "lighting": row.get("lighting"),
        "session": row.get("rig_session") or rec_id,
        "cameras": list(cameras),
        "raw": {"name": bag.name, "size": raw["size"], "sha256": raw["sha256"]},
        "clocks": clocks,
        "clock_mapping": "t_ref = offset_us + (1 + drift) * t_sensor; "
                         "t_sensor = (t_ref - offset_us) / (1 + drift)",
        "overrides": overrides,
        "counts": counts,
        "export_options": {k: v for k, v in sorted(opts.items()) if k != "digest_cache"},
    }


def _remove_stale_temporaries(target: Path) -> None:
    """Drop atomic_path temporaries a killed earlier run left next to ``target``."""
    for stale in target.parent.glob(f".{target.name}.tmp-*"):
        log.warning("removing %s, left by an interrupted run", stale)
        shutil.rmtree(stale, ignore_errors=True)


def publish_recording(export_dir: Path, dst: Path) -> int:
    """Hard-link (or copy, across file systems) an export folder into the release, atomically.

    Returns the number of files. The release copy shares inodes with ``work/{rec}/export``;
    every stage replaces files by rename, never writes into them, so the links stay exact.
    """
    export_dir, dst = Path(export_dir), Path(dst)
    if not (export_dir / "files.json").is_file():
        raise ReleaseError(f"{export_dir}: not a complete export (no files.json)")
    listed = read_json(export_dir / "files.json")
    # Only what files.json lists (and itself): Snakemake's .snakemake_timestamp in the
    # directory output is bookkeeping, not data.
    files = [export_dir / rel for rel in sorted(listed)] + [export_dir / "files.json"]
    _remove_stale_temporaries(dst)
    with atomic_path(dst) as tmp:
        for f in files:
            target = tmp / f.relative_to(export_dir)
            target.parent.mkdir(parents=True, exist_ok=True)
            _link_or_copy(f, target)
    return len(files)


# ---------------------------------------------------------------- command line

def add_cli(subparsers) -> None:
    p = subparsers.add_parser("export", help="export one recording's release folder")
    p.add_argument("rec")
    p.add_argument("--work", default="work", type=Path)
    p.add_argument("--bag", required=True, type=Path)
    p.add_argument("--session", default=None)
    p.add_argument("--cameras", nargs="+", default=["davis", "evk4"])
    p.add_argument("--out", type=Path, default=None)
    p.set_defaults(func=_cli)


def _cli(args: argparse.Namespace) -> int:
    w = args.work / args.rec
    session = args.session or args.rec
    export_recording(args.rec, {"id": args.rec}, w / "ingest", w / "sync.json",
                     args.work / "calib" / session / "calibration.json", w / "aligned",
                     w / "render", args.bag, args.out or w / "export", {}, args.cameras)
    return 0
