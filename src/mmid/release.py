"""Release-wide aggregates: splits, SHA256SUMS, manifest, dataset card, Croissant, stats, QA.

``build_release`` reads the published recording folders (``recordings/{rec}/``, each with its
``files.json`` written by ``mmid.export``) and writes, atomically and byte-reproducibly:
``splits/{train,val,test}.txt``, ``manifest.json``, ``README.md``, ``croissant.json``,
``stats.md``, ``stats.json``, ``qa.md`` and, last, ``SHA256SUMS``.
``verify_release`` (``mmid verify``) rechecks every checksum and schema.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid import __version__
from mmid.errors import ReleaseError
from mmid.export import (
    EVENT_SCHEMA,
    FRAME_SCHEMA,
    IMU_SCHEMA,
    SAMPLE_SCHEMA,
    TRIGGER_SCHEMA,
    describe_file,
    sha256_file,
)
from mmid.formats import arrow
from mmid.formats.files import atomic_path, dumps_json, read_json

log = logging.getLogger(__name__)

SPLITS = ("train", "val", "test")
AGGREGATE_FILES = ("manifest.json", "README.md", "croissant.json", "stats.md", "stats.json",
                   "qa.md") + tuple(f"splits/{s}.txt" for s in SPLITS)
DEFAULT_OPTIONS: dict = {
    "name": "mmid",
    "pretty_name": "Multi-Modal Indoor Dataset for Event-based Monocular Depth Estimation",
    "description": ("Indoor recordings of a social robot (Bender) with an Intel RealSense D435i "
                    "(RGB, depth, IMU), an iniVation DAVIS346 (events, grey frames, IMU) and a "
                    "Prophesee EVK4 (events), time-synchronised and spatially aligned."),
    "url": "https://example.org/mmid",
    "license": "cc-by-4.0",
    "license_url": "https://creativecommons.org/licenses/by/4.0/",
    "citation": ("@misc{mmid, title={Multi-Modal Indoor Dataset for Event-based Monocular "
                 "Depth Estimation by Mobile Robots}}"),
    "date_published": "",
    "split_seed": "mmid-splits-v1",
    "fractions": {"train": 0.7, "val": 0.15, "test": 0.15},
    "fractions_by_environment": {},
    "exclude": [],
    "qa": {"min_sync_confidence": 0.5, "max_calibration_error_px": 3.0,
           "min_valid_density": 0.3},
}


def _options(options: dict | None) -> dict:
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    opts["qa"] = {**DEFAULT_OPTIONS["qa"], **(options or {}).get("qa", {})}
    return opts


# ---------------------------------------------------------------- splits

def _unit_hash(seed: str, rec_id: str) -> float:
    """The recording id mapped to [0, 1): independent of every other recording."""
    h = hashlib.sha256(f"{seed}\0{rec_id}".encode()).digest()
    return int.from_bytes(h[:8], "big") / 2.0**64


def assign_splits(rows: dict[str, dict], options: dict) -> dict[str, str]:
    """Split per recording: the sheet's pin, else its hash against its stratum's fractions.

    Each recording's split depends only on its own id, its environment and the configured
    fractions, so adding recordings never moves an existing one.
    """
    opts = _options(options)
    out: dict[str, str] = {}
    for rec in sorted(rows):
        row = rows[rec]
        pin = row.get("split")
        if pin not in (None, ""):
            if pin not in SPLITS:
                raise ReleaseError(f"sequences row {rec!r}: split {pin!r} is not one of "
                                   f"{', '.join(SPLITS)}")
            out[rec] = pin
            continue
        env = row.get("environment") or ""
        fr = {**opts["fractions"], **opts["fractions_by_environment"].get(env, {})}
        total = sum(float(fr.get(s, 0.0)) for s in SPLITS)
        if total <= 0:
            raise ReleaseError(f"release.fractions for environment {env!r} sum to {total}")
        u = _unit_hash(f"{opts['split_seed']}\0{env}", rec) * total
        acc = 0.0
        out[rec] = SPLITS[-1]
        for s in SPLITS:
            acc += float(fr.get(s, 0.0))
            if u < acc:
                out[rec] = s
                break
    return out


# ---------------------------------------------------------------- reading recordings

def _load_recording(rec_dir: Path) -> tuple[dict, dict]:
    files_json = rec_dir / "files.json"
    meta_json = rec_dir / "meta.json"
    for p in (files_json, meta_json):
        if not p.exists():
            raise ReleaseError(f"{p}: missing; {rec_dir.name} was not exported completely")
    files = read_json(files_json)
    for rel, entry in files.items():
        p = rec_dir / rel
        if not p.is_file():
            raise ReleaseError(f"{p}: listed in {files_json} but missing")
        if p.stat().st_size != entry["size"]:
            raise ReleaseError(f"{p}: size {p.stat().st_size} differs from {files_json} "
                               f"({entry['size']})")
    return files, read_json(meta_json)


def code_version() -> str:
    """``git describe`` of the source tree when it is a checkout, else the package version."""
    here = Path(__file__).resolve().parent
    try:
        r = subprocess.run(["git", "describe", "--tags", "--always", "--dirty"], cwd=here,
                           capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return __version__
    return f"{__version__}+g{r.stdout.strip()}" if r.returncode == 0 and r.stdout.strip() \
        else __version__


def config_hash(config: dict) -> str:
    return hashlib.sha256(dumps_json(config).encode()).hexdigest()


# ---------------------------------------------------------------- stats and QA

def _rows(files: dict, rel: str) -> int:
    e = files.get(rel)
    if e is None:
        return 0
    if "rows" in e:
        return int(e["rows"])
    return int(e["shape"][0])


def recording_stats(files: dict) -> dict:
    return {
        "rgb_images": _rows(files, "frames/d435i_color.npy"),
        "depth_images": _rows(files, "frames/d435i_depth.npy"),
        "davis_frames": _rows(files, "frames/davis.npy"),
        "davis_events": _rows(files, "events/davis.parquet"),
        "evk4_events": _rows(files, "events/evk4.parquet"),
        "davis_imu_samples": _rows(files, "imu/davis_imu.parquet"),
        "d435i_imu_samples": _rows(files, "imu/d435i_imu.parquet"),
        "davis_samples": _rows(files, "samples/davis.parquet"),
        "evk4_samples": _rows(files, "samples/evk4.parquet"),
        "bytes": sum(int(e["size"]) for e in files.values()),
    }


TABLE_II = (("Rosbag sequences", "recordings"), ("D435i RGB images", "rgb_images"),
            ("D435i depth images", "depth_images"), ("DAVIS346 frames", "davis_frames"),
            ("DAVIS346 events", "davis_events"), ("EVK4 events", "evk4_events"),
            ("DAVIS346 IMU samples", "davis_imu_samples"),
            ("D435i IMU samples", "d435i_imu_samples"))


def compute_stats(per_rec: dict[str, dict], splits: dict[str, str], rows: dict) -> dict:
    keys = [k for _, k in TABLE_II if k != "recordings"] + ["davis_samples", "evk4_samples",
                                                             "bytes"]

    def total(recs: list[str]) -> dict:
        t = {"recordings": len(recs)}
        for k in keys:
            t[k] = sum(per_rec[r][k] for r in recs)
        return t

    recs = sorted(per_rec)
    envs = sorted({rows[r].get("environment") or "" for r in recs})
    return {
        "total": total(recs),
        "by_split": {s: total([r for r in recs if splits[r] == s]) for s in SPLITS},
        "by_environment": {e: total([r for r in recs if (rows[r].get("environment") or "")
                                     == e]) for e in envs},
        "recordings": {r: per_rec[r] for r in recs},
    }


def _human(n: int) -> str:
    for div, suf in ((1e9, "B"), (1e6, "M"), (1e3, "K")):
        if n >= div:
            return f"{n / div:.2f}{suf}"
    return str(n)


def stats_markdown(stats: dict, version: str) -> str:
    t = stats["total"]
    lines = [f"# Release {version}: dataset summary", "",
             "Computed from the release's own files (the dataset paper's Table II).", "",
             "| Data | Total | exact |", "|---|---:|---:|"]
    lines += [f"| {label} | {_human(t[k])} | {t[k]} |" for label, k in TABLE_II]
    lines += ["", "## By split", "", "| split | recordings | depth images | DAVIS events | "
              "EVK4 events | DAVIS samples | EVK4 samples |", "|---|---:|---:|---:|---:|---:|---:|"]
    for s, v in stats["by_split"].items():
        lines.append(f"| {s} | {v['recordings']} | {v['depth_images']} | {v['davis_events']} | "
                     f"{v['evk4_events']} | {v['davis_samples']} | {v['evk4_samples']} |")
    lines += ["", "## By environment", "", "| environment | recordings | depth images |",
              "|---|---:|---:|"]
    for e, v in stats["by_environment"].items():
        lines.append(f"| {e} | {v['recordings']} | {v['depth_images']} |")
    return "\n".join(lines) + "\n"


def _numbers(d: object, prefix: str = "") -> dict[str, float]:
    """Flatten the numeric leaves of a nested dict: ``{"a.b": 1.0}``."""
    out: dict[str, float] = {}
    if isinstance(d, dict):
        for k, v in sorted(d.items()):
            out.update(_numbers(v, f"{prefix}{k}."))
    elif isinstance(d, int | float) and not isinstance(d, bool):
        out[prefix.rstrip(".")] = float(d)
    return out


def _sync_confidence(clock: dict) -> float | None:
    """The evidence's ``confidence``, else its normalised correlation peak height(s).

    mmid.sync records ``peak`` (and, per route, ``*.peak``); the weakest route counts.
    """
    ev = clock.get("evidence") or {}
    if "confidence" in ev:
        return float(ev["confidence"])
    peaks = [v for k, v in _numbers(ev).items() if k == "peak" or k.endswith(".peak")]
    return min(peaks) if peaks else None


def recording_qa(rec_dir: Path, meta: dict, bounds: dict) -> dict:
    """Sync confidence, calibration error and valid-depth density of one recording, flagged."""
    flags: list[str] = []
    sync = read_json(rec_dir / "sync.json")
    calib = read_json(rec_dir / "calibration.json")
    sync_conf: dict[str, float | None] = {}
    for name, c in sorted((sync.get("clocks") or {}).items()):
        if c.get("method") == "reference":
            continue
        conf = _sync_confidence(c)
        sync_conf[name] = None if conf is None else float(conf)
        if c.get("override"):
            flags.append(f"{name}: manual clock override")
        elif conf is None:
            flags.append(f"{name}: sync confidence not recorded")
        elif conf < bounds["min_sync_confidence"]:
            flags.append(f"{name}: sync confidence {conf:.3f} < {bounds['min_sync_confidence']}")
    calib_err: dict[str, dict[str, float]] = {}
    cams = calib.get("cameras") or calib
    for cam in meta.get("cameras", []):
        c = cams.get(cam) or {}
        after = {k: v for k, v in _numbers(c.get("after")).items()}
        calib_err[cam] = after
        if c.get("flag"):
            flags.append(f"{cam}: calibration flagged: {c['flag']}")
        for k, v in after.items():
            if k.endswith("_px") and v > bounds["max_calibration_error_px"]:
                flags.append(f"{cam}: calibration {k} = {v:.3f} px > "
                             f"{bounds['max_calibration_error_px']}")
    density: dict[str, float] = {}
    for cam in meta.get("cameras", []):
        p = rec_dir / "samples" / f"{cam}.parquet"
        vf = arrow.to_numpy(arrow.read_parquet(p, columns=["valid_fraction"]).column(0))
        density[cam] = float(vf.mean()) if vf.size else 0.0
        if density[cam] < bounds["min_valid_density"]:
            flags.append(f"{cam}: valid-depth density {density[cam]:.3f} < "
                         f"{bounds['min_valid_density']}")
    return {"sync_confidence": sync_conf, "calibration_error": calib_err,
            "valid_density": density, "flags": flags}


def qa_markdown(qa: dict[str, dict], bounds: dict, version: str, excluded: list[str]) -> str:
    lines = [f"# Release {version}: quality summary", "",
             f"Bounds: sync confidence >= {bounds['min_sync_confidence']}, calibration error "
             f"<= {bounds['max_calibration_error_px']} px, valid-depth density >= "
             f"{bounds['min_valid_density']}.", "",
             "| recording | sync confidence | calibration error (after) | valid-depth density "
             "| flags |", "|---|---|---|---|---|"]
    for rec in sorted(qa):
        q = qa[rec]
        sc = ", ".join(f"{k} {'n/a' if v is None else f'{v:.3f}'}"
                       for k, v in q["sync_confidence"].items())
        ce = "; ".join(f"{cam}: " + ", ".join(f"{k} {v:.3g}" for k, v in d.items())
                       for cam, d in q["calibration_error"].items())
        vd = ", ".join(f"{k} {v:.3f}" for k, v in q["valid_density"].items())
        fl = "; ".join(q["flags"]) or "ok"
        lines.append(f"| {rec} | {sc} | {ce} | {vd} | {fl} |")
    n_flag = sum(1 for q in qa.values() if q["flags"])
    lines += ["", f"{n_flag} of {len(qa)} recordings flagged."]
    if excluded:
        lines += ["", "Excluded from this release by configuration: " + ", ".join(excluded)]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- card and Croissant

CROISSANT_CONTEXT = {
    "@language": "en", "@vocab": "https://schema.org/", "citeAs": "cr:citeAs",
    "column": "cr:column", "conformsTo": "dct:conformsTo", "cr": "http://mlcommons.org/croissant/",
    "rai": "http://mlcommons.org/croissant/RAI/", "data": {"@id": "cr:data", "@type": "@json"},
    "dataType": {"@id": "cr:dataType", "@type": "@vocab"}, "dct": "http://purl.org/dc/terms/",
    "equivalentProperty": "cr:equivalentProperty",
    "examples": {"@id": "cr:examples", "@type": "@json"}, "extract": "cr:extract",
    "field": "cr:field", "fileProperty": "cr:fileProperty", "fileObject": "cr:fileObject",
    "fileSet": "cr:fileSet", "format": "cr:format", "includes": "cr:includes",
    "isLiveDataset": "cr:isLiveDataset", "jsonPath": "cr:jsonPath", "key": "cr:key",
    "md5": "cr:md5", "parentField": "cr:parentField", "path": "cr:path",
    "recordSet": "cr:recordSet", "references": "cr:references", "regex": "cr:regex",
    "repeated": "cr:repeated", "replace": "cr:replace", "samplingRate": "cr:samplingRate",
    "sc": "https://schema.org/", "separator": "cr:separator", "source": "cr:source",
    "subField": "cr:subField", "transform": "cr:transform",
}

_PA_TO_SC = {"int64": "sc:Integer", "uint16": "sc:Integer", "uint8": "sc:Integer",
             "double": "sc:Float", "string": "sc:Text"}

# (file-set id, glob under recordings/*/, schema, description)
PARQUET_KINDS = (
    ("events_{cam}", "events/{cam}.parquet", EVENT_SCHEMA,
     "{cam} events: t (µs, reference clock), x, y (pixels), p (1 = ON, 0 = OFF)"),
    ("samples_{cam}", "samples/{cam}.parquet", SAMPLE_SCHEMA,
     "{cam} sample index: window end t_ref (µs, reference clock), source frames, "
     "valid-depth fraction, and the sample's .npz file"),
)
IMU_KINDS = (("imu_{imu}", "imu/{imu}.parquet", IMU_SCHEMA,
              "{imu}: t (µs, reference clock), gyro gx gy gz (rad/s), accel ax ay az (m/s²)"),)
FRAME_KINDS = (("frames_{stream}", "frames/{stream}.parquet", FRAME_SCHEMA,
                "{stream} frame timestamps: index into {stream}.npy, t (µs, reference clock)"),)


def _kinds(cameras: list[str], imus: list[str], streams: list[str]) -> list[tuple]:
    out = []
    for cam in cameras:
        out += [(i.format(cam=cam), g.format(cam=cam), s, d.format(cam=cam))
                for i, g, s, d in PARQUET_KINDS]
    for imu in imus:
        out += [(i.format(imu=imu), g.format(imu=imu), s, d.format(imu=imu))
                for i, g, s, d in IMU_KINDS]
    for st in streams:
        out += [(i.format(stream=st), g.format(stream=st), s, d.format(stream=st))
                for i, g, s, d in FRAME_KINDS]
    return out


def croissant(opts: dict, version: str, kinds: list[tuple], cameras: list[str],
              sums: dict[str, str]) -> dict:
    """Croissant 1.1 metadata: one FileSet and RecordSet per Parquet kind, FileObjects for splits."""
    dist: list[dict] = []
    records: list[dict] = []
    for s in SPLITS:
        rel = f"splits/{s}.txt"
        dist.append({"@type": "cr:FileObject", "@id": f"split_{s}", "name": f"split_{s}",
                     "description": f"Recording ids of the {s} split, one per line.",
                     "contentUrl": rel, "encodingFormat": "text/plain", "sha256": sums[rel]})
    for fid, glob, schema, desc in kinds:
        # FileSet and RecordSet ids must differ: JSON-LD merges nodes sharing an @id.
        dist.append({"@type": "cr:FileSet", "@id": f"{fid}_files", "name": f"{fid}_files",
                     "description": desc, "encodingFormat": "application/x-parquet",
                     "includes": f"recordings/*/{glob}"})
        fields = [{"@type": "cr:Field", "@id": f"{fid}/{f.name}", "name": f.name,
                   "dataType": _PA_TO_SC[str(f.type)],
                   "source": {"fileSet": {"@id": f"{fid}_files"},
                              "extract": {"column": f.name}}}
                  for f in schema]
        records.append({"@type": "cr:RecordSet", "@id": fid, "name": fid, "description": desc,
                        "field": fields})
    for cam in cameras:
        dist.append({"@type": "cr:FileSet", "@id": f"sample_arrays_{cam}",
                     "name": f"sample_arrays_{cam}",
                     "description": f"{cam}: one numpy .npz per sample (depth in metres, "
                                    "reprojected RGB, event representations)",
                     "encodingFormat": "application/x-npz",
                     "includes": f"recordings/*/samples/{cam}/*.npz"})
    doc = {"@context": CROISSANT_CONTEXT, "@type": "sc:Dataset", "name": opts["name"],
           "description": opts["description"], "conformsTo": "http://mlcommons.org/croissant/1.1",
           "citeAs": opts["citation"], "license": opts["license_url"], "url": opts["url"],
           "version": version, "distribution": dist, "recordSet": records}
    if opts["date_published"]:
        doc["datePublished"] = opts["date_published"]
    return doc


def dataset_card(opts: dict, version: str, splits: dict[str, str], kinds: list[tuple],
                 stats: dict, cameras: list[str]) -> str:
    """README.md: Hugging Face YAML front matter, then every file's schema and conventions."""
    import yaml

    configs = []
    for fid, glob, _, _ in kinds:
        data_files = []
        for s in SPLITS:
            recs = sorted(r for r, v in splits.items() if v == s)
            if recs:
                data_files.append({"split": s, "path": [f"recordings/{r}/{glob}" for r in recs]})
        if data_files:
            configs.append({"config_name": fid, "data_files": data_files})
    front = {"license": opts["license"], "pretty_name": opts["pretty_name"],
             "tags": ["event-camera", "depth-estimation", "robotics", "neuromorphic"],
             "task_categories": ["depth-estimation"], "configs": configs}
    t = stats["total"]
    yml = yaml.safe_dump(front, sort_keys=True, default_flow_style=False, allow_unicode=True)
    table = "\n".join(f"| {label} | {t[k]} |" for label, k in TABLE_II)
    split_lines = "\n".join(f"- `{s}`: {stats['by_split'][s]['recordings']} recordings "
                            f"(`splits/{s}.txt`)" for s in SPLITS)
    cams = ", ".join(f"`{c}`" for c in cameras)
    return f"""---
{yml}---

# {opts['pretty_name']} — release {version}

{opts['description']}

## Contents

| Data | Total |
|---|---:|
{table}

Splits are by recording (a recording is never in two splits), stratified by environment and
stable when recordings are added (a hash of the recording id against the configured
fractions; the sequence sheet's `split` column pins a recording):
{split_lines}

## Conventions

- **Time**: every timestamp is `int64` microseconds in the **reference clock** (the D435i's).
  Each recording's `meta.json` gives the mapping per sensor clock,
  `t_ref = offset_us + (1 + drift) * t_sensor`, so raw sensor time is recoverable.
- **Polarity**: `uint8`, `1` = ON (log-intensity increase), `0` = OFF.
- **Pixels**: x right, y down, (0, 0) is the centre of the top-left pixel.
- **Camera frames**: OpenCV optical (x right, y down, z forward); `T_a_b` maps points in frame
  `b` to frame `a`; the reference frame is the D435i colour camera `d435i_color`.
- **Depth**: aligned samples hold `float32` metres, `0` = invalid. Native D435i depth frames
  (`frames/d435i_depth.npy`) are `uint16` millimetres as recorded, `0` = invalid.
- **Images**: RGB `(H, W, 3)` uint8 in RGB order; grey `(H, W)` uint8.
- **Sample windows**: half-open `[t_end - L, t_end)` ending at the depth frame's timestamp
  `t_ref`, taken in the event camera's own clock (`t_end` = `t_ref` mapped with the
  recording's clock mapping), so the window holds exactly the camera's events of that
  interval; `L`, the per-sample event counts and the representation parameters and
  conventions are in `samples/{{cam}}.json` (`render`).

## Files (per recording, under `recordings/<id>/`)

| file | schema |
|---|---|
| `events/{{cam}}.parquet` | `t` int64 µs (ref clock), `x` uint16, `y` uint16, `p` uint8, none null; sorted by `t`; zstd over delta-coded (DELTA_BINARY_PACKED) pages; row groups of ~1M rows |
| `events/{{cam}}.index.npy` | int64; `index[k]` = first row with `t >= index_t0_us + k * 1000`, last entry = row count (events of millisecond `k` are rows `index[k]:index[k+1]`) |
| `events/{{cam}}.json` | `width`, `height`, `count`, `t0_us`, `t1_us`, `index_t0_us`, `index_step_us` |
| `events/{{cam}}_trigger.parquet` | external triggers (when recorded): `t` int64 µs (ref clock), `p` uint8, `id` uint8 |
| `imu/{{imu}}.parquet` | `t` int64 µs (ref clock), `gx gy gz` rad/s, `ax ay az` m/s², float64; `imu` is `d435i_imu` or `davis_imu` |
| `frames/{{stream}}.npy` | `(N, H, W[, 3])` as recorded: `d435i_color` RGB uint8, `d435i_depth` uint16 mm, `davis` grey uint8 |
| `frames/{{stream}}.parquet` | `index` int64 (row in the .npy), `t` int64 µs (header stamp, ref clock) |
| `frames/{{stream}}.json` | the stream's intrinsics (`camera_info`: `width`, `height`, `K`, `D`, `distortion_model`, `frame_id`) |
| `samples/{{cam}}.parquet` | `sample` int64, `t_ref` int64 µs (window end), `depth_frame`, `rgb_frame` int64 (rows of the native streams), `valid_fraction` float64, `file` (path of the .npz, relative to the recording) |
| `samples/{{cam}}/{{i:06d}}.npz` | one sample: `depth` float32 `(H, W)` metres (0 invalid), `rgb` uint8 `(H, W, 3)` (0 where no source pixel), and the representations `acc` int8 {{-1,0,1}}, `sae` float32, `behi` uint8, `tencode` uint8 `(H, W, 3)`, `eros` uint8, `voxel` float32 `(B, H, W)`, as configured; each a `.npy` zip member, stored or deflated (by default the mostly-empty representations `acc`, `sae`, `behi`, `tencode`, `voxel`), both read by `numpy.load`; member dtypes and shapes, and which are deflated (`deflated`), in `samples/{{cam}}.json` |
| `samples/{{cam}}.json` | member dtypes/shapes, the camera model (`K`, `D`, size), `T_cam_ref`, render parameters |
| `sync.json` | clock mappings with their evidence (method, correlation peak figures, residuals, override) |
| `calibration.json` | per camera intrinsics, `T_cam_ref` and its physical prior, the fit used (`estimate`: pose or rotation), before/after error figures, flags |
| `ingest_report.json` | per topic message counts, spans, rates, and every drop or repair |
| `meta.json` | sheet row, environment, lighting, rig session, clocks, overrides, counts, raw bag size and sha256, export options |
| `files.json` | size, sha256 and rows/shape of every other file of the recording |

Event cameras in this release: {cams}.

Release-wide files: `splits/{{train,val,test}}.txt`, `manifest.json` (every file's size,
sha256 and rows or shape; code version, config hash, pipeline parameters, raw recordings'
sizes and hashes), `stats.md`/`stats.json`, `qa.md`, `croissant.json` (Croissant 1.1),
`SHA256SUMS` (check with `sha256sum -c SHA256SUMS` from this folder, or `mmid verify .`).

## Loading

```python
from mmid.dataset import open_release
rel = open_release("path/to/release")
for s in rel.samples("train", "davis", modalities=["depth", "acc"]):
    s["depth"], s["acc"]          # numpy arrays
```
Without mmid: `numpy.load(".../samples/davis/000000.npz")["depth"]` and
`pyarrow.parquet.read_table(".../events/davis.parquet")`.

## License

{opts['license']} ({opts['license_url']})

## Citation

```bibtex
{opts['citation']}
```
"""


# ---------------------------------------------------------------- build

def build_release(version: str, rows: dict[str, dict], recordings_dir: Path, out_dir: Path,
                  options: dict, config: dict) -> dict:
    """Write the release-wide files of ``out_dir`` from the published recordings in ``rows``.

    Recording folders under ``recordings_dir`` that are not in ``rows`` (left from an earlier
    build, or excluded) are removed so the release holds nothing unlisted.
    """
    opts = _options(options)
    recordings_dir, out_dir = Path(recordings_dir), Path(out_dir)
    excluded = sorted(set(opts["exclude"]))
    rows = {r: v for r, v in rows.items() if r not in excluded}
    if not rows:
        raise ReleaseError(f"{out_dir}: no recordings to release")
    if recordings_dir.exists():
        for d in sorted(recordings_dir.iterdir()):
            if d.name not in rows:
                log.warning("removing %s: not part of release %s", d, version)
                if d.is_dir():
                    shutil.rmtree(d)
                else:
                    d.unlink()
    # Temporaries of a killed earlier run (atomic_path siblings) must not reach the release.
    for stale in sorted([*out_dir.glob(".*.tmp-*"), *out_dir.glob("splits/.*.tmp-*")]):
        log.warning("removing leftover temporary %s", stale)
        if stale.is_dir():
            shutil.rmtree(stale)
        else:
            stale.unlink()
    files: dict[str, dict] = {}
    per_rec: dict[str, dict] = {}
    qa: dict[str, dict] = {}
    raw: dict[str, dict] = {}
    cameras: set[str] = set()
    imus: set[str] = set()
    streams: set[str] = set()
    for rec in sorted(rows):
        rec_dir = recordings_dir / rec
        rfiles, meta = _load_recording(rec_dir)
        prefix = f"{recordings_dir.relative_to(out_dir).as_posix()}/{rec}"
        for rel, entry in rfiles.items():
            files[f"{prefix}/{rel}"] = entry
        files[f"{prefix}/files.json"] = describe_file(rec_dir / "files.json", "files.json")
        per_rec[rec] = recording_stats(rfiles)
        qa[rec] = recording_qa(rec_dir, meta, opts["qa"])
        raw[rec] = meta["raw"]
        cameras.update(meta["cameras"])
        imus.update(Path(r).stem for r in rfiles if r.startswith("imu/"))
        streams.update(Path(r).stem for r in rfiles
                       if r.startswith("frames/") and r.endswith(".parquet"))
    splits = assign_splits(rows, opts)
    stats = compute_stats(per_rec, splits, rows)
    kinds = _kinds(sorted(cameras), sorted(imus), sorted(streams))

    texts: dict[str, str] = {}
    for s in SPLITS:
        texts[f"splits/{s}.txt"] = "".join(f"{r}\n" for r in sorted(splits) if splits[r] == s)
    texts["stats.json"] = dumps_json(stats)
    texts["stats.md"] = stats_markdown(stats, version)
    texts["qa.md"] = qa_markdown(qa, opts["qa"], version, excluded)
    sums = {rel: hashlib.sha256(t.encode()).hexdigest() for rel, t in texts.items()}
    texts["croissant.json"] = dumps_json(croissant(opts, version, kinds, sorted(cameras), sums))
    texts["README.md"] = dataset_card(opts, version, splits, kinds, stats, sorted(cameras))
    manifest_files = dict(files)
    for rel, t in texts.items():
        b = t.encode()
        manifest_files[rel] = {"size": len(b), "sha256": hashlib.sha256(b).hexdigest()}
    manifest = {
        "version": version, "code_version": code_version(), "config_hash": config_hash(config),
        "parameters": config, "release_options": opts, "splits": splits, "excluded": excluded,
        "raw_recordings": raw, "files": dict(sorted(manifest_files.items())),
    }
    texts["manifest.json"] = dumps_json(manifest)
    for rel, t in texts.items():
        b = t.encode()
        files[rel] = {"size": len(b), "sha256": hashlib.sha256(b).hexdigest()}
    sums_text = "".join(f"{files[rel]['sha256']}  {rel}\n" for rel in sorted(files))
    for rel in sorted(texts):
        with atomic_path(out_dir / rel) as tmp:
            tmp.write_text(texts[rel])
    # SHA256SUMS last: its presence means the release's aggregates are complete.
    with atomic_path(out_dir / "SHA256SUMS") as tmp:
        tmp.write_text(sums_text)
    log.info("release %s: %d recordings, %d files", version, len(rows), len(files))
    return {"version": version, "recordings": sorted(rows), "splits": splits,
            "files": len(files), "stats": stats["total"]}


def stats_figure(stats_json: Path, out_png: Path) -> None:
    """Per-recording events and depth frames: the report's release statistics figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = read_json(stats_json)["recordings"]
    names = sorted(recs)
    fig, axes = plt.subplots(1, 2, figsize=(10, 0.4 * len(names) + 1.5))
    y = np.arange(len(names))
    axes[0].barh(y - 0.2, [recs[n]["davis_events"] / 1e6 for n in names], 0.4, label="DAVIS")
    axes[0].barh(y + 0.2, [recs[n]["evk4_events"] / 1e6 for n in names], 0.4, label="EVK4")
    axes[0].set_xlabel("events (millions)")
    axes[0].legend()
    axes[1].barh(y, [recs[n]["depth_images"] for n in names])
    axes[1].set_xlabel("depth frames")
    for ax in axes:
        ax.set_yticks(y, names)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, format="png", dpi=80)
    plt.close(fig)


# ---------------------------------------------------------------- verify

def _read_sums(path: Path) -> dict[str, str]:
    out = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        h, sep, rel = line.partition("  ")
        if not sep or len(h) != 64:
            raise ReleaseError(f"{path}: line {n} is not '<sha256>  <path>'")
        out[rel] = h
    return out


_SCHEMAS = (("events/*_trigger.parquet", TRIGGER_SCHEMA), ("events/*.parquet", EVENT_SCHEMA),
            ("imu/*.parquet", IMU_SCHEMA), ("frames/*.parquet", FRAME_SCHEMA),
            ("samples/*.parquet", SAMPLE_SCHEMA))


def _check_recording(rec_dir: Path, rel_base: str, problems: list[str]) -> None:
    """Schemas and internal consistency of one recording folder."""
    try:
        files = read_json(rec_dir / "files.json")
    except (OSError, ValueError) as exc:
        problems.append(f"{rel_base}/files.json: unreadable ({exc})")
        return
    on_disk = {p.relative_to(rec_dir).as_posix() for p in rec_dir.rglob("*") if p.is_file()}
    for rel in sorted(on_disk - set(files) - {"files.json"}):
        problems.append(f"{rel_base}/{rel}: not listed in files.json")
    for rel in sorted(set(files) - on_disk):
        problems.append(f"{rel_base}/{rel}: listed in files.json but missing")
    for pattern, schema in _SCHEMAS:
        for p in sorted(rec_dir.glob(pattern)):
            rel = p.relative_to(rec_dir).as_posix()
            if schema is EVENT_SCHEMA and rel.endswith("_trigger.parquet"):
                continue
            try:
                pf = pq.ParquetFile(p)
            except Exception as exc:  # pyarrow raises several types for a corrupt file
                problems.append(f"{rel_base}/{rel}: not a readable Parquet file ({exc})")
                continue
            got = pf.schema_arrow.remove_metadata()
            if not got.equals(schema):
                problems.append(f"{rel_base}/{rel}: schema {got} differs from {schema}")
                continue
            if rel in files and files[rel].get("rows") != pf.metadata.num_rows:
                problems.append(f"{rel_base}/{rel}: {pf.metadata.num_rows} rows, files.json "
                                f"says {files[rel].get('rows')}")
            if "t" in schema.names and schema is not FRAME_SCHEMA:
                _check_sorted(pf, f"{rel_base}/{rel}", problems)
    for p in sorted(rec_dir.glob("events/*.index.npy")):
        rel = p.relative_to(rec_dir).as_posix()
        idx = np.load(p, allow_pickle=False)
        events = p.with_name(p.name.replace(".index.npy", ".parquet"))
        n = pq.ParquetFile(events).metadata.num_rows if events.exists() else -1
        if idx.dtype != np.int64 or idx.size == 0 or idx[-1] != n or np.any(np.diff(idx) < 0):
            problems.append(f"{rel_base}/{rel}: not a non-decreasing int64 index ending at "
                            f"the event count {n}")
    for p in sorted(rec_dir.glob("samples/*.json")):
        cam = p.stem
        desc = read_json(p)
        want = {k: f"{v['dtype']}{v['shape']}" for k, v in desc["members"].items()}
        for f in sorted((rec_dir / "samples" / cam).glob("*.npz")):
            rel = f.relative_to(rec_dir).as_posix()
            try:
                got = describe_file(f, rel)["members"]
            except Exception as exc:  # zipfile/numpy raise several types for a corrupt file
                problems.append(f"{rel_base}/{rel}: not a readable .npz ({exc})")
                continue
            if got != want:
                problems.append(f"{rel_base}/{rel}: members {got} differ from {want}")


def _check_sorted(pf: pq.ParquetFile, name: str, problems: list[str]) -> None:
    col = pf.schema_arrow.get_field_index("t")
    last = None
    for g in range(pf.metadata.num_row_groups):
        st = pf.metadata.row_group(g).column(col).statistics
        if st is None or not st.has_min_max:
            continue
        if st.min > st.max or (last is not None and st.min < last):
            problems.append(f"{name}: row group {g} is not sorted by t")
            return
        last = st.max


def verify_release(path: Path) -> list[str]:
    """Every problem of a release folder (empty when it verifies), each naming its file."""
    root = Path(path)
    problems: list[str] = []
    sums_path = root / "SHA256SUMS"
    if not sums_path.is_file():
        return [f"{sums_path}: missing"]
    listed: dict[str, str] = {}
    try:
        listed.update(_read_sums(sums_path))
    except ReleaseError as exc:
        return [str(exc)]
    base_sums = root / "baseline" / "SHA256SUMS"
    if base_sums.is_file():
        try:
            listed.update({f"baseline/{k}": v for k, v in _read_sums(base_sums).items()})
        except ReleaseError as exc:
            problems.append(str(exc))
    for rel, want in sorted(listed.items()):
        p = root / rel
        if not p.is_file():
            problems.append(f"{rel}: listed in SHA256SUMS but missing")
        elif sha256_file(p) != want:
            problems.append(f"{rel}: sha256 mismatch")
    on_disk = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    for rel in sorted(on_disk - set(listed) - {"SHA256SUMS", "baseline/SHA256SUMS"}):
        problems.append(f"{rel}: listed in neither SHA256SUMS nor baseline/SHA256SUMS")
    try:
        manifest = read_json(root / "manifest.json")
    except (OSError, ValueError) as exc:
        problems.append(f"manifest.json: unreadable ({exc})")
        manifest = {"files": {}}
    for rel, entry in sorted(manifest.get("files", {}).items()):
        if listed.get(rel) != entry.get("sha256"):
            problems.append(f"{rel}: manifest.json and SHA256SUMS disagree")
    for name in ("croissant.json", "stats.json"):
        try:
            json.loads((root / name).read_text())
        except (OSError, ValueError) as exc:
            problems.append(f"{name}: unreadable ({exc})")
    seen: dict[str, str] = {}
    for s in SPLITS:
        p = root / "splits" / f"{s}.txt"
        if not p.is_file():
            problems.append(f"splits/{s}.txt: missing")
            continue
        for n, rec in enumerate(p.read_text().split(), 1):
            if rec in seen:
                problems.append(f"splits/{s}.txt: line {n}: {rec} is also in {seen[rec]}")
            seen[rec] = s
            if not (root / "recordings" / rec).is_dir():
                problems.append(f"splits/{s}.txt: line {n}: no recording folder {rec}")
    rec_root = root / "recordings"
    for d in sorted(rec_root.iterdir()) if rec_root.is_dir() else []:
        if d.name not in seen:
            problems.append(f"recordings/{d.name}: in no split")
        _check_recording(d, f"recordings/{d.name}", problems)
    return problems


# ---------------------------------------------------------------- command line

def add_cli(subparsers) -> None:
    p = subparsers.add_parser("verify", help="check a release's checksums and schemas")
    p.add_argument("release", type=Path)
    p.set_defaults(func=_cli_verify)


def _cli_verify(args: argparse.Namespace) -> int:
    problems = verify_release(args.release)
    for msg in problems:
        print(f"{args.release}: {msg}")
    if problems:
        print(f"{args.release}: {len(problems)} problem(s)")
        return 1
    print(f"{args.release}: OK")
    return 0
