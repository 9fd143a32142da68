"""build_release: the release-wide files from the published recordings, SHA256SUMS last."""

from __future__ import annotations

import logging
import shutil
import subprocess
from pathlib import Path

from mmid import __version__
from mmid.errors import ReleaseCorrupt, ReleaseIncomplete
from mmid.formats import release_layout as layout
from mmid.formats.checksums import sums_text, text_entry
from mmid.formats.file_entries import describe_file
from mmid.formats.files import atomic_path, dumps_json, json_sha256, read_json
from mmid.release.card import croissant, dataset_card, parquet_kinds
from mmid.release.options import release_options
from mmid.release.qa import qa_markdown, recording_qa
from mmid.release.splits import assign_splits, split_texts
from mmid.release.stats import compute_stats, recording_stats, stats_figure, stats_markdown

log = logging.getLogger(__name__)


def load_recording(rec_dir: Path) -> tuple[dict, dict]:
    """A published recording's files.json and meta.json, its files checked against the listing."""
    files_json = rec_dir / layout.FILES
    meta_json = rec_dir / layout.META
    for p in (files_json, meta_json):
        if not p.exists():
            raise ReleaseIncomplete(f"{p}: missing; {rec_dir.name} was not exported completely")
    files = read_json(files_json)
    for rel, entry in files.items():
        p = rec_dir / rel
        if not p.is_file():
            raise ReleaseIncomplete(f"{p}: listed in {files_json} but missing")
        if p.stat().st_size != entry["size"]:
            raise ReleaseCorrupt(f"{p}: size {p.stat().st_size} differs from {files_json} "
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


def _remove_unlisted(recordings_dir: Path, out_dir: Path, rows: dict, version: str) -> None:
    """Recording folders not in ``rows``, and temporaries of a killed earlier run, removed."""
    if recordings_dir.exists():
        for d in sorted(recordings_dir.iterdir()):
            if d.name not in rows:
                log.warning("removing %s: not part of release %s", d, version)
                if d.is_dir():
                    shutil.rmtree(d)
                else:
                    d.unlink()
    # Temporaries of a killed earlier run (atomic_path siblings) must not reach the release.
    for stale in sorted([*out_dir.glob(".*.tmp-*"),
                         *out_dir.glob(f"{layout.SPLITS_DIR}/.*.tmp-*")]):
        log.warning("removing leftover temporary %s", stale)
        if stale.is_dir():
            shutil.rmtree(stale)
        else:
            stale.unlink()


def build_release(version: str, rows: dict[str, dict], recordings_dir: Path, out_dir: Path,
                  options: dict, config: dict, config_hash: str | None = None) -> dict:
    """Write the release-wide files of ``out_dir`` from the published recordings in ``rows``.

    ``config`` is the resolved config the manifest records, ``config_hash`` its hash where the
    caller has it (the workflow computes it once, ``mmid.config.resolve_config``).

    Recording folders under ``recordings_dir`` that are not in ``rows`` (left from an earlier
    build, or excluded) are removed so the release holds nothing unlisted.
    """
    opts = release_options(options)
    recordings_dir, out_dir = Path(recordings_dir), Path(out_dir)
    excluded = sorted(set(opts["exclude"]))
    rows = {r: v for r, v in rows.items() if r not in excluded}
    if not rows:
        raise ReleaseIncomplete(f"{out_dir}: no recordings to release")
    _remove_unlisted(recordings_dir, out_dir, rows, version)
    files: dict[str, dict] = {}
    per_rec: dict[str, dict] = {}
    qa: dict[str, dict] = {}
    raw: dict[str, dict] = {}
    cameras: set[str] = set()
    imus: set[str] = set()
    streams: set[str] = set()
    recorded: set[str] = set()
    for rec in sorted(rows):
        rec_dir = recordings_dir / rec
        rfiles, meta = load_recording(rec_dir)
        prefix = f"{recordings_dir.relative_to(out_dir).as_posix()}/{rec}"
        for rel, entry in rfiles.items():
            files[f"{prefix}/{rel}"] = entry
        files[f"{prefix}/{layout.FILES}"] = describe_file(rec_dir / layout.FILES, layout.FILES)
        per_rec[rec] = recording_stats(rfiles, rec_dir)
        qa[rec] = recording_qa(rec_dir, meta, opts["qa"])
        raw[rec] = meta["raw"]
        cameras.update(meta["cameras"])
        imus.update(Path(r).stem for r in rfiles if r.startswith(f"{layout.IMU}/"))
        streams.update(Path(r).stem for r in rfiles
                       if r.startswith(f"{layout.FRAMES}/") and r.endswith(".parquet"))
        recorded.update(Path(r).stem for r in rfiles
                        if r.startswith(f"{layout.FRAMES}/{layout.RECORDED}/")
                        and r.endswith(".parquet"))
    splits = assign_splits(rows, opts)
    stats = compute_stats(per_rec, splits, rows)
    kinds = parquet_kinds(sorted(cameras), sorted(imus), sorted(streams), sorted(recorded))

    texts: dict[str, str] = split_texts(splits)
    texts[layout.STATS_JSON] = dumps_json(stats)
    texts[layout.STATS_MD] = stats_markdown(stats, version)
    texts[layout.QA_MD] = qa_markdown(qa, opts["qa"], version, excluded)
    sums = {rel: text_entry(t)["sha256"] for rel, t in texts.items()}
    texts[layout.CROISSANT] = dumps_json(croissant(opts, version, kinds, sorted(cameras), sums))
    texts[layout.CARD] = dataset_card(opts, version, splits, kinds, stats, sorted(cameras),
                                      set(files))
    manifest_files = dict(files)
    for rel, t in texts.items():
        manifest_files[rel] = text_entry(t)
    manifest = {
        "version": version, "code_version": code_version(), "config_hash": config_hash or json_sha256(config),
        "parameters": config, "release_options": opts, "splits": splits, "excluded": excluded,
        "raw_recordings": raw, "files": dict(sorted(manifest_files.items())),
    }
    texts[layout.MANIFEST] = dumps_json(manifest)
    for rel, t in texts.items():
        files[rel] = text_entry(t)
    for rel in sorted(texts):
        with atomic_path(out_dir / rel) as tmp:
            tmp.write_text(texts[rel])
    # SHA256SUMS last: its presence means the release's aggregates are complete.
    with atomic_path(out_dir / layout.SHA256SUMS) as tmp:
        tmp.write_text(sums_text(files))
    log.info("release %s: %d recordings, %d files", version, len(rows), len(files))
    return {"version": version, "recordings": sorted(rows), "splits": splits,
            "files": len(files), "stats": stats["total"]}


def release_data(version: str, rows: dict[str, dict], release_dir: Path, options: dict,
                 config: dict, config_hash: str, figure: Path) -> dict:
    """The release_data rule: :func:`build_release` over ``release_dir``'s own recordings,
    then the release statistics figure for the report."""
    release = layout.ReleaseLayout(Path(release_dir))
    summary = build_release(version, rows, release.recordings_dir, release.root, options,
                            config, config_hash)
    stats_figure(release.root / layout.STATS_JSON, Path(figure))
    return summary
