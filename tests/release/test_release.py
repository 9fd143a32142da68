"""Release-wide aggregates and `mmid verify` on releases built from small exports."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from helpers.export_intermediates import make_intermediates

from mmid.cli import main as mmid_main
from mmid.errors import (
    ConfigError,
    ReleaseChecksumMismatch,
    ReleaseCorrupt,
    ReleaseError,
    ReleaseIncomplete,
)
from mmid.export import export_recording
from mmid.formats.files import read_json
from mmid.release import (
    AGGREGATE_FILES,
    SPLITS,
    assign_splits,
    build_release,
    release_problems,
    verify_release,
)

RECS = {"rec_a": 0, "rec_b": 1, "rec_c": 2}
CONFIG = {"version": "9.9.9", "cameras": ["davis", "evk4"], "export": {}}


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Three exported recordings (rec_c with poor depth, to be flagged by QA)."""
    root = tmp_path_factory.mktemp("work")
    rows = {}
    for rec, seed in RECS.items():
        kw = make_intermediates(root, rec, seed=seed, valid=0.1 if rec == "rec_c" else 0.9)
        export_recording(**kw)
        rows[rec] = kw["row"]
    return root, rows


def _publish(root: Path, rows: dict, rel: Path) -> None:
    for rec in rows:
        shutil.copytree(root / "work" / rec / "export", rel / "recordings" / rec,
                        copy_function=os.link)


def _build(exports, rel: Path, rows=None, options=None):
    root, all_rows = exports
    rows = rows or all_rows
    _publish(root, rows, rel)
    return build_release("9.9.9", rows, rel / "recordings", rel, options or {}, CONFIG)


def test_release_files_checksums_and_verify(exports, tmp_path):
    rel = tmp_path / "release"
    summary = _build(exports, rel)
    for name in ("SHA256SUMS", "manifest.json", "README.md", "croissant.json", "stats.md",
                 "stats.json", "qa.md", *(f"splits/{s}.txt" for s in SPLITS)):
        assert (rel / name).is_file(), name
    assert sorted(AGGREGATE_FILES) == sorted(
        p.relative_to(rel).as_posix() for p in rel.rglob("*")
        if p.is_file() and "recordings" not in p.parts and p.name != "SHA256SUMS")
    r = subprocess.run(["sha256sum", "--quiet", "-c", "SHA256SUMS"], cwd=rel,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    listed = [line.split("  ", 1)[1] for line in (rel / "SHA256SUMS").read_text().splitlines()]
    on_disk = sorted(p.relative_to(rel).as_posix() for p in rel.rglob("*") if p.is_file())
    assert sorted(listed) == [p for p in on_disk if p != "SHA256SUMS"]
    assert verify_release(rel) == []
    assert mmid_main(["verify", str(rel)]) == 0

    split_of = {}
    for s in SPLITS:
        for rec in (rel / "splits" / f"{s}.txt").read_text().split():
            assert rec not in split_of
            split_of[rec] = s
    assert split_of == summary["splits"] and sorted(split_of) == sorted(RECS)

    manifest = read_json(rel / "manifest.json")
    entry = manifest["files"]["recordings/rec_a/events/davis.parquet"]
    assert entry["rows"] == 4000 and len(entry["sha256"]) == 64
    assert manifest["raw_recordings"]["rec_b"]["size"] == 4096
    assert len(manifest["config_hash"]) == 64 and manifest["code_version"]
    assert manifest["parameters"] == CONFIG

    stats = read_json(rel / "stats.json")["total"]
    assert stats["recordings"] == 3
    assert stats["davis_events"] == stats["evk4_events"] == 3 * 4000
    assert stats["depth_images"] == stats["rgb_images"] == stats["davis_frames"] == 3 * 4
    assert stats["davis_imu_samples"] == 3 * 60
    assert "| DAVIS346 events | 12.00K | 12000 |" in (rel / "stats.md").read_text()

    qa = (rel / "qa.md").read_text()
    line_c = next(line for line in qa.splitlines() if line.startswith("| rec_c "))
    line_a = next(line for line in qa.splitlines() if line.startswith("| rec_a "))
    assert "valid-depth density" in line_c and line_a.endswith("| ok |")
    assert "davis 0.900" in line_a and "evk4 0.700" in line_a  # weakest route's peak

    card = (rel / "README.md").read_text()
    front = yaml.safe_load(card.split("---\n")[1])
    assert front["license"] == "cc-by-4.0"
    cfg = {c["config_name"]: c for c in front["configs"]}
    assert {"events_davis", "samples_evk4", "imu_davis_imu", "frames_d435i_depth"} <= set(cfg)
    paths = [p for d in cfg["samples_davis"]["data_files"] for p in d["path"]]
    assert all((rel / p).is_file() for p in paths) and len(paths) == 3
    assert "reference clock" in card and "1` = ON" in card


def test_croissant_validates_with_mlcroissant(exports, tmp_path):
    mlc = pytest.importorskip("mlcroissant")
    rel = tmp_path / "release"
    _build(exports, rel)
    doc = json.loads((rel / "croissant.json").read_text())
    assert doc["conformsTo"] == "http://mlcommons.org/croissant/1.1"
    ds = mlc.Dataset(jsonld=rel / "croissant.json")  # raises on validation errors
    assert not ds.metadata.issues.errors
    records = list(ds.records("samples_davis"))
    assert len(records) == 9  # 3 recordings x 3 samples


def test_two_builds_identical_and_stable_with_more_recordings(exports, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _build(exports, a)
    _build(exports, b)
    assert (a / "SHA256SUMS").read_bytes() == (b / "SHA256SUMS").read_bytes()
    for name in ("manifest.json", "README.md", "croissant.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    # Fewer recordings: each remaining one keeps its split.
    root, rows = exports
    c = tmp_path / "c"
    small = {k: rows[k] for k in ("rec_a", "rec_b")}
    s2 = _build(exports, c, rows=small)["splits"]
    s3 = read_json(a / "manifest.json")["splits"]
    assert all(s3[r] == s2[r] for r in small)


def test_verify_names_bad_files(exports, tmp_path):
    rel = tmp_path / "release"
    _build(exports, rel)
    base = rel / "baseline"
    base.mkdir()
    (base / "metrics.csv").write_text("a,b\n1,2\n")
    (base / "SHA256SUMS").write_text(
        subprocess.run(["sha256sum", "metrics.csv"], cwd=base, capture_output=True,
                       text=True, check=True).stdout)
    assert verify_release(rel) == []
    (base / "stray.png").write_bytes(b"x")
    (rel / "recordings" / "rec_a" / "notes.txt").write_text("x")
    target = rel / "recordings" / "rec_b" / "events" / "evk4.parquet"
    data = bytearray(target.read_bytes())
    target.unlink()  # a hard link: replace, never write through to the export
    data[len(data) // 2] ^= 0xFF
    target.write_bytes(bytes(data))
    (rel / "recordings" / "rec_c" / "samples" / "davis" / "000001.npz").unlink()
    problems = verify_release(rel)
    text = "\n".join(problems)
    typed = {str(p): type(p) for p in release_problems(rel)}
    assert list(typed) == problems
    assert typed["recordings/rec_b/events/evk4.parquet: sha256 mismatch"] \
        is ReleaseChecksumMismatch
    assert typed["recordings/rec_c/samples/davis/000001.npz: listed in SHA256SUMS but "
                 "missing"] is ReleaseIncomplete
    assert typed["recordings/rec_a/notes.txt: not listed in files.json"] is ReleaseCorrupt
    assert "baseline/stray.png: listed in neither" in text
    assert "recordings/rec_a/notes.txt: listed in neither" in text
    assert "recordings/rec_a/notes.txt: not listed in files.json" in text
    assert "recordings/rec_b/events/evk4.parquet: sha256 mismatch" in text
    assert "recordings/rec_c/samples/davis/000001.npz: listed in SHA256SUMS but missing" in text
    assert mmid_main(["verify", str(rel)]) == 1


def test_verify_checks_schemas(exports, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    rel = tmp_path / "release"
    _build(exports, rel)
    target = rel / "recordings" / "rec_a" / "imu" / "davis_imu.parquet"
    table = pq.read_table(target).drop_columns(["gz"])
    target.unlink()
    pq.write_table(table, target)
    problems = verify_release(rel)
    assert any(p.startswith("recordings/rec_a/imu/davis_imu.parquet: schema") for p in problems)
    target = rel / "recordings" / "rec_b" / "events" / "davis.parquet"
    t = pq.read_table(target)
    target.unlink()
    pq.write_table(pa.table({c: t.column(c).to_numpy()[::-1] for c in t.column_names},
                            schema=t.schema), target, row_group_size=1000)
    assert any("davis.parquet: row group" in p and "not sorted" in p
               for p in verify_release(rel))


def test_excluded_and_stale_recordings_leave_the_release(exports, tmp_path):
    rel = tmp_path / "release"
    out = _build(exports, rel, options={"exclude": ["rec_c"]})
    assert out["recordings"] == ["rec_a", "rec_b"]
    assert not (rel / "recordings" / "rec_c").exists()
    assert "rec_c" not in (rel / "SHA256SUMS").read_text()
    assert "Excluded from this release by configuration: rec_c" in (rel / "qa.md").read_text()
    assert verify_release(rel) == []


def test_assign_splits_pins_strata_and_stability():
    envs = ("corridor", "classroom", "office")
    rows = {f"r{i:04d}": {"environment": envs[i % 3]} for i in range(600)}
    opts = {"fractions": {"train": 0.6, "val": 0.2, "test": 0.2}}
    s1 = assign_splits(rows, opts)
    assert s1 == assign_splits(dict(reversed(list(rows.items()))), opts)
    for env in envs:
        recs = [r for r in rows if rows[r]["environment"] == env]
        frac = sum(s1[r] == "train" for r in recs) / len(recs)
        assert 0.5 < frac < 0.7, (env, frac)
    more = dict(rows, **{f"n{i:04d}": {"environment": envs[i % 3]} for i in range(300)})
    s2 = assign_splits(more, opts)
    assert all(s2[r] == s1[r] for r in rows)
    pinned = dict(rows, r0000={"environment": "corridor", "split": "test"},
                  r0001={"environment": "office", "split": "val"})
    s3 = assign_splits(pinned, opts)
    assert s3["r0000"] == "test" and s3["r0001"] == "val"
    by_env = assign_splits(rows, {**opts, "fractions_by_environment": {
        "office": {"train": 0.0, "val": 0.0, "test": 1.0}}})
    assert all(by_env[r] == "test" for r in rows if rows[r]["environment"] == "office")
    with pytest.raises(ReleaseError, match="r0002"):
        assign_splits({"r0002": {"split": "holdout"}}, opts)
    with pytest.raises(ConfigError, match="'corridor' sum to 0"):
        assign_splits(rows, {"fractions_by_environment": {
            "corridor": {"train": 0.0, "val": 0.0, "test": 0.0}}})


def test_frames_released_as_recorded_are_described_where_they_exist(tmp_path):
    """Croissant gets a RecordSet for frames/recorded/, its bytes typed as images; the card's
    configs list that table for the recordings that hold it, not for every recording."""
    import cv2
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq
    import yaml
    from helpers.export_intermediates import make_intermediates

    from mmid.formats.release_layout import RECORDED_FRAME_SCHEMA

    rel = tmp_path / "release"
    rows = {}
    for rec, seed in (("r_jpeg", 5), ("r_raw", 6)):
        kw = make_intermediates(tmp_path / "work", rec, seed=seed, cameras=("davis",))
        if rec == "r_jpeg":
            frames = kw["ingest_dir"] / "frames"
            color = np.load(frames / "d435i_color.npy")
            jpegs = [cv2.imencode(".jpg", f[:, :, ::-1])[1].tobytes() for f in color]
            (frames / "d435i_color.npy").unlink()
            (frames / "recorded").mkdir()
            pq.write_table(pa.table({"index": np.arange(len(jpegs)),
                                     "format": ["rgb8; jpeg compressed bgr8"] * len(jpegs),
                                     "data": jpegs}, RECORDED_FRAME_SCHEMA),
                           frames / "recorded" / "d435i_color.parquet")
            # compressedDepth: ROS 1's 12-byte header (format, two floats), then the PNG
            depth = np.load(frames / "d435i_depth.npy")
            head = np.array([0], "<i4").tobytes() + np.array([0, 0], "<f4").tobytes()
            pngs = [head + cv2.imencode(".png", d)[1].tobytes() for d in depth]
            (frames / "d435i_depth.npy").unlink()
            pq.write_table(pa.table({"index": np.arange(len(pngs)),
                                     "format": ["16UC1; compressedDepth png"] * len(pngs),
                                     "data": pngs}, RECORDED_FRAME_SCHEMA),
                           frames / "recorded" / "d435i_depth.parquet")
        kw["out_dir"] = rel / "recordings" / rec
        export_recording(**kw)
        rows[rec] = dict(kw["row"], split="train")
    build_release("9.9.9", rows, rel / "recordings", rel, {}, CONFIG)
    doc = json.loads((rel / "croissant.json").read_text())
    rs = {r["@id"]: r for r in doc["recordSet"]}
    fields = {f["name"]: f["dataType"] for f in rs["recorded_d435i_color"]["field"]}
    assert fields == {"index": "sc:Integer", "format": "sc:Text", "data": "sc:ImageObject"}
    # compressedDepth's bytes are no image Croissant can decode: the column stays out
    fields = {f["name"]: f["dataType"] for f in rs["recorded_d435i_depth"]["field"]}
    assert fields == {"index": "sc:Integer", "format": "sc:Text"}
    fileset = next(d for d in doc["distribution"] if d["@id"] == "recorded_d435i_color_files")
    assert fileset["includes"] == "recordings/*/frames/recorded/d435i_color.parquet"
    front = yaml.safe_load((rel / "README.md").read_text().split("---")[1])
    configs = {c["config_name"]: c["data_files"] for c in front["configs"]}
    assert configs["recorded_d435i_color"] == [
        {"split": "train", "path": ["recordings/r_jpeg/frames/recorded/d435i_color.parquet"]}]
    assert len(configs["frames_d435i_color"][0]["path"]) == 2
    mlc = pytest.importorskip("mlcroissant")
    ds = mlc.Dataset(jsonld=rel / "croissant.json")
    assert not ds.metadata.issues.errors
    assert len(list(ds.records("recorded_d435i_depth"))) == len(pngs)
    images = [r["recorded_d435i_color/data"] for r in ds.records("recorded_d435i_color")]
    assert len(images) == len(jpegs)
    # mlcroissant decodes with PIL, the pipeline with OpenCV: two JPEG decoders
    want = cv2.imdecode(np.frombuffer(jpegs[0], np.uint8), cv2.IMREAD_COLOR_RGB)
    got = np.asarray(images[0])
    assert got.shape == want.shape
    assert np.abs(got.astype(int) - want).max() <= 2
