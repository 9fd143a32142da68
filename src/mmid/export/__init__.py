"""export: one recording's intermediates into its final, version-independent release folder.

``export_recording(...)`` writes ``work/{rec}/export/``: everything the release publishes for
the recording, with every timestamp mapped into the reference clock (the D435i's), in the
layout of ``mmid.formats.release_layout``:

- ``events/{cam}.parquet`` (t, x, y, p) with a millisecond-to-row index, ``imu/{imu}.parquet``,
  ``frames/{stream}.npy`` + ``.parquet`` + ``.json`` (native streams);
- ``samples/{cam}.parquet`` (the sample index) and ``samples/{cam}/{i:06d}.npz`` (one small zip
  per sample holding reprojected depth, reprojected RGB and every representation: the render
  stage's files, hard-linked);
- ``sync.json``, ``calibration.json``, ``ingest_report.json`` (evidence), ``meta.json``;
- ``files.json``: size, sha256 and rows or shape of every other file, so release-wide
  aggregates never have to rehash the data (``describe_file``).

``publish_recording(export_dir, dst)`` hard-links it into a release; ``raw_digest(bag)`` is
the raw recording's size and sha256, cached by stat. The dataset card (``mmid.release``)
documents every file's schema. CLI: ``mmid export REC --bag BAG``.
"""

from __future__ import annotations

from mmid.export.digests import raw_digest
from mmid.export.pipeline import DEFAULT_OPTIONS, export_recording
from mmid.export.publish import publish_recording, publish_with_receipt
from mmid.export.tables import ms_index, normalize_polarity
from mmid.formats.file_entries import describe_file

__all__ = ["DEFAULT_OPTIONS", "describe_file", "export_recording", "ms_index",
           "normalize_polarity", "publish_recording", "publish_with_receipt", "raw_digest"]
