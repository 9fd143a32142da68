"""release: the release-wide files over the published recordings, and their verification.

``build_release(version, rows, recordings_dir, out_dir, options, config)`` reads the published
recording folders (``recordings/{rec}/``, each with its ``files.json`` written by
``mmid.export``) and writes, atomically and byte-reproducibly: ``splits/{train,val,test}.txt``,
``manifest.json``, ``README.md`` (the dataset card), ``croissant.json``, ``stats.md``,
``stats.json``, ``qa.md`` and, last, ``SHA256SUMS`` (names: ``mmid.formats.release_layout``).
``verify_release(path)`` rechecks every checksum and schema (``release_problems``: the same,
as typed errors). ``assign_splits`` decides each recording's split. CLI: ``mmid verify``.
"""

from __future__ import annotations

from mmid.dataset import release_problems, verify_release
from mmid.formats.release_layout import AGGREGATE_FILES, SPLITS
from mmid.release.build import build_release, code_version, release_data
from mmid.release.options import DEFAULT_OPTIONS
from mmid.release.qa import gather_figures
from mmid.release.splits import assign_splits
from mmid.release.stats import stats_figure

__all__ = ["AGGREGATE_FILES", "DEFAULT_OPTIONS", "SPLITS", "assign_splits", "build_release",
           "code_version", "gather_figures", "release_data", "release_problems",
           "stats_figure", "verify_release"]
