"""The release's descriptions: the dataset card (README.md) and its Croissant 1.1 metadata.

Both describe the same Parquet kinds (:func:`parquet_kinds`): one Hugging Face config and one
Croissant FileSet/RecordSet per kind.
"""

from __future__ import annotations

import pyarrow as pa

from mmid.formats import release_layout as layout
from mmid.formats.release_layout import (
    EVENT_SCHEMA,
    FRAME_SCHEMA,
    IMU_SCHEMA,
    RECORDED_FRAME_SCHEMA,
    RECORDINGS,
    SAMPLE_SCHEMA,
    SPLITS,
    recording_dir,
    sample_files_glob,
    split_list,
)
from mmid.formats.sample_times import COLOR_STREAM
from mmid.release.stats import TABLE_II, UNSTATED, breakdown_tables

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
# A recorded colour frame's bytes are the camera's own JPEG or PNG: an image to Croissant. A
# recorded depth frame's are compressedDepth (a 12-byte header, then PNG or RVL), which no
# Croissant type decodes: that column stays out of its RecordSet (the card describes it).
_IMAGE_BYTES = {f"recorded_{COLOR_STREAM}"}

# (file-set id, the table's name in a recording folder, schema, description)
PARQUET_KINDS = (
    ("events_{cam}", layout.event_table, EVENT_SCHEMA,
     "{cam} events: t (µs, reference clock), x, y (pixels), p (1 = ON, 0 = OFF)"),
    ("samples_{cam}", layout.sample_table, SAMPLE_SCHEMA,
     "{cam} sample index: window end t_ref (µs, reference clock), source frames, "
     "valid-depth fraction, and the sample's .npz file"),
)
IMU_KINDS = (("imu_{imu}", layout.imu_table, IMU_SCHEMA,
              "{imu}: t (µs, reference clock), gyro gx gy gz (rad/s), accel ax ay az (m/s²)"),)
FRAME_KINDS = (("frames_{stream}", layout.frame_table, FRAME_SCHEMA,
                "{stream} frame timestamps: index into {stream}.npy (or recorded/{stream}.parquet), "
                "t (µs, reference clock)"),)
RECORDED_KINDS = (("recorded_{stream}", layout.recorded_frames, RECORDED_FRAME_SCHEMA,
                   "{stream} frames as recorded (a compressed stream): index (the frame's row "
                   "in frames_{stream}), format (the message's format field), data (its JPEG "
                   "or PNG bytes; compressedDepth keeps its 12-byte header before the PNG)"),)


def parquet_kinds(cameras: list[str], imus: list[str], streams: list[str],
                  recorded: list[str] = ()) -> list[tuple]:
    """(id, name in a recording folder, schema, description) of every Parquet table kind;
    ``recorded``: the streams some recording releases as recorded (``frames/recorded/``)."""
    out = []
    for cam in cameras:
        out += [(i.format(cam=cam), name(cam), s, d.format(cam=cam))
                for i, name, s, d in PARQUET_KINDS]
    for imu in imus:
        out += [(i.format(imu=imu), name(imu), s, d.format(imu=imu))
                for i, name, s, d in IMU_KINDS]
    for st in streams:
        out += [(i.format(stream=st), name(st), s, d.format(stream=st))
                for i, name, s, d in FRAME_KINDS]
    for st in recorded:
        out += [(i.format(stream=st), name(st), s, d.format(stream=st))
                for i, name, s, d in RECORDED_KINDS]
    return out


def _field_type(kind_id: str, f: pa.Field) -> str | None:
    """The field's Croissant dataType; None for a column Croissant cannot read."""
    if pa.types.is_binary(f.type):
        return "sc:ImageObject" if kind_id in _IMAGE_BYTES else None
    return _PA_TO_SC[str(f.type)]


def croissant(opts: dict, version: str, kinds: list[tuple], cameras: list[str],
              sums: dict[str, str]) -> dict:
    """Croissant 1.1 metadata: one FileSet and RecordSet per Parquet kind, FileObjects for splits."""
    dist: list[dict] = []
    records: list[dict] = []
    for s in SPLITS:
        rel = split_list(s)
        dist.append({"@type": "cr:FileObject", "@id": f"split_{s}", "name": f"split_{s}",
                     "description": f"Recording ids of the {s} split, one per line.",
                     "contentUrl": rel, "encodingFormat": "text/plain", "sha256": sums[rel]})
    for fid, table, schema, desc in kinds:
        # FileSet and RecordSet ids must differ: JSON-LD merges nodes sharing an @id.
        dist.append({"@type": "cr:FileSet", "@id": f"{fid}_files", "name": f"{fid}_files",
                     "description": desc, "encodingFormat": "application/x-parquet",
                     "includes": f"{RECORDINGS}/*/{table}"})
        fields = [{"@type": "cr:Field", "@id": f"{fid}/{f.name}", "name": f.name,
                   "dataType": dtype,
                   "source": {"fileSet": {"@id": f"{fid}_files"},
                              "extract": {"column": f.name}}}
                  for f in schema for dtype in [_field_type(fid, f)] if dtype is not None]
        records.append({"@type": "cr:RecordSet", "@id": fid, "name": fid, "description": desc,
                        "field": fields})
    for cam in cameras:
        dist.append({"@type": "cr:FileSet", "@id": f"sample_arrays_{cam}",
                     "name": f"sample_arrays_{cam}",
                     "description": f"{cam}: one numpy .npz per sample (depth in 0.1 mm steps, "
                                    "reprojected RGB, event representations)",
                     "encodingFormat": "application/x-npz",
                     "includes": f"{RECORDINGS}/*/{sample_files_glob(cam)}"})
    doc = {"@context": CROISSANT_CONTEXT, "@type": "sc:Dataset", "name": opts["name"],
           "description": opts["description"], "conformsTo": "http://mlcommons.org/croissant/1.1",
           "citeAs": opts["citation"], "license": opts["license_url"], "url": opts["url"],
           "version": version, "distribution": dist, "recordSet": records}
    if opts["date_published"]:
        doc["datePublished"] = opts["date_published"]
    return doc


def dataset_card(opts: dict, version: str, splits: dict[str, str], kinds: list[tuple],
                 stats: dict, cameras: list[str], released: set[str] | None = None) -> str:
    """README.md: Hugging Face YAML front matter, then every file's schema and conventions.

    ``released``: the release's file paths; a config lists only the tables that exist (a
    stream recorded compressed in some recordings only, an IMU a recording lacks).
    """
    import yaml

    configs = []
    for fid, name, _, _ in kinds:
        data_files = []
        for s in SPLITS:
            paths = [f"{recording_dir(r)}/{name}" for r in sorted(splits) if splits[r] == s]
            if released is not None:
                paths = [q for q in paths if q in released]
            if paths:
                data_files.append({"split": s, "path": paths})
        if data_files:
            configs.append({"config_name": fid, "data_files": data_files})
    front = {"license": opts["license"], "pretty_name": opts["pretty_name"],
             "tags": ["event-camera", "depth-estimation", "robotics", "neuromorphic"],
             "task_categories": ["depth-estimation"], "configs": configs}
    t = stats["total"]
    yml = yaml.safe_dump(front, sort_keys=True, default_flow_style=False, allow_unicode=True)
    table = "\n".join(f"| {label} | {t[k]} |" for label, k in TABLE_II)
    breakdown = breakdown_tables(stats)
    split_lines = "\n".join(f"- `{s}`: {stats['by_split'][s]['recordings']} recordings "
                            f"(`{split_list(s)}`)" for s in SPLITS)
    cams = ", ".join(f"`{c}`" for c in cameras)
    return f"""---
{yml}---

# {opts['pretty_name']} — release {version}

{opts['description']}

## Contents

| Data | Total |
|---|---:|
{table}

The same by lighting and by activity (`static`: nothing moves but the robot; `people`: people
move through the scene), from the sequence sheet's `lighting` and `activity` columns; a
synthetic recording without `activity` is static, a real one `{UNSTATED}`:

{breakdown}
Splits are by recording (a recording is never in two splits), stratified by environment and
stable when recordings are added (a hash of the recording id against the configured
fractions; the sequence sheet's `split` column pins a recording):
{split_lines}

## Conventions

- **Time**: every timestamp is `int64` microseconds in the **reference clock** (the D435i's).
  Each recording's `meta.json` gives the mapping per sensor clock,
  `t_ref = offset_us + (1 + drift) * t_sensor`, so raw sensor time is recoverable. The
  recordings of one rig session share each sensor's drift, fitted across them (and, where
  their drivers ran through the session, one clock line); `sync.json`'s `session_drift`
  gives it beside the recording's own.
- **Polarity**: `uint8`, `1` = ON (log-intensity increase), `0` = OFF.
- **Pixels**: x right, y down, (0, 0) is the centre of the top-left pixel.
- **Camera frames**: OpenCV optical (x right, y down, z forward); `T_a_b` maps points in frame
  `b` to frame `a`; the reference frame is the D435i colour camera `d435i_color`.
- **Depth**: aligned samples store `uint32` steps of 0.1 mm, `0` = invalid (metres: the float32
  nearest to `value / 10000`, which `mmid.dataset` hands out; the steps keep every reprojected
  value to within 0.05 mm of the D435i's 1-mm depth). Native D435i depth frames
  (`frames/d435i_depth.npy`, or as recorded in `frames/recorded/`) are `uint16` millimetres,
  `0` = invalid.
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
| `frames/{{stream}}.npy` | `(N, H, W[, 3])` decoded: `d435i_color` RGB uint8, `d435i_depth` uint16 mm, `davis` grey uint8 |
| `frames/recorded/{{stream}}.parquet` | instead of the `.npy`, for a stream recorded compressed: `index` int64 (the frame's row), `format` string and `data` binary, each message's own fields untouched (JPEG or PNG colour; `compressedDepth` with its 12-byte header); decoded (e.g. `cv2.imdecode`, colour from BGR to RGB; `mmid.dataset`'s `Release.frames(rec, stream)` reads either form decoded, frame by frame) they are the `.npy` frames described in `frames/{{stream}}.json` (`shape`, `dtype`, `stored`) |
| `frames/{{stream}}.parquet` | `index` int64 (row in the .npy or the recorded table), `t` int64 µs (header stamp, ref clock) |
| `frames/{{stream}}.json` | the stream's intrinsics (`camera_info`: `width`, `height`, `K`, `D`, `distortion_model`, `frame_id`) |
| `samples/{{cam}}.parquet` | `sample` int64, `t_ref` int64 µs (window end), `depth_frame`, `rgb_frame` int64 (rows of the native streams), `valid_fraction` float64, `file` (path of the .npz, relative to the recording) |
| `samples/{{cam}}/{{i:06d}}.npz` | one sample: `depth` uint32 `(H, W)` steps of 0.1 mm (0 invalid; metres = value / 10000), `rgb` uint8 `(H, W, 3)` (0 where no source pixel), and the representations `acc` int8 {{-1,0,1}}, `sae` float32, `behi` uint8, `tencode` uint8 `(H, W, 3)`, `eros` uint8, `voxel` float32 `(B, H, W)`, as configured; the mostly-empty ones (`sparse`, by default `acc`, `sae`, `behi`, `tencode`, `voxel`) stored at their support: `support` uint32 `(n,)` the flat pixel indices `y * W + x` (ascending) where any of them is not zero, `frame_shape` int64 `[H, W]`, and each one's values there, `(n,)` (`tencode` `(n, 3)`, `voxel` `(B, n)`), zero elsewhere; each a `.npy` zip member, deflated (by default every member) or stored, both read by `numpy.load`; member dtypes and shapes (a sparse one's `n` null), which are deflated (`deflated`) and which sparse (`sparse`), in `samples/{{cam}}.json` |
| `samples/{{cam}}.json` | member dtypes/shapes, the camera model (`K`, `D`, size), `T_cam_ref`, render parameters |
| `sync.json` | clock mappings with their evidence (method, correlation peak figures, residuals, override; `session_drift`: the drift pooled over the rig session, the recording's own beside it) |
| `calibration.json` | per camera intrinsics, `T_cam_ref` and its physical prior, the fit used (`estimate`: pose or rotation), before/after error figures, flags |
| `ingest_report.json` | per topic message counts, spans, rates, the layout read (raw, compressed, compressedDepth), stream faults (gaps, repeated or backward stamps, stamps far from their record time, clock jumps), every drop or repair with its policy, the topics ignored and why, the bag's container, and camera_info checked against the rig |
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
    s["depth"], s["acc"]          # numpy arrays; depth in float32 metres
```
In PyTorch (`pip install 'mmid[torch]'`), a split as a `Dataset` of tensors, batched with the
events' varying lengths:
```python
from torch.utils.data import DataLoader
from mmid.dataset import ReleaseDataset, collate
ds = ReleaseDataset("path/to/release", "train", ["davis"], ["depth", "voxel", "events"])
batch = next(iter(DataLoader(ds, batch_size=8, num_workers=2, collate_fn=collate)))
```
`mmid.dataset` hands out the depth in float32 metres and every representation dense. Without
mmid, with numpy alone:
```python
z = numpy.load(".../samples/davis/000000.npz")
depth_m = z["depth"] / 10000                      # 0 = invalid
h, w = z["frame_shape"]
voxel = numpy.zeros((z["voxel"].shape[0], h * w), z["voxel"].dtype)
voxel[:, z["support"]] = z["voxel"]               # (B, H * W); acc, sae, behi: out[support] = z[...]
voxel = voxel.reshape(-1, h, w)
```
and `pyarrow.parquet.read_table(".../events/davis.parquet")`.

## License

{opts['license']} ({opts['license_url']})

## Citation

```bibtex
{opts['citation']}
```
"""
