"""The work tree: where each stage puts one recording's intermediates, and the synthetic bags.

The workflow's rules name their inputs and outputs through these (with ``"{rec}"``-style
wildcards for arguments), and so do the commands that run a stage by hand, so no path of an
intermediate is spelled twice:

- ``work/{rec}/ingest/`` (``mmid.formats.ingest_layout``), ``sync_measured.json`` (the
  recording's clocks measured alone) and ``sync.json`` (with its rig session's drift; both
  ``mmid.formats.clock_mapping``), ``aligned/`` (``mmid.formats.aligned_layout``),
  ``render/`` (``mmid.formats.sample_layout.RenderLayout``), ``export/`` (a recording's
  release folder, ``mmid.formats.release_layout``), ``qa/{figure}.png``;
- ``work/calib/{session}/calibration.json`` (``mmid.formats.calibration_result``) and its
  ``overlay_{cam}.png``, one per rig session;
- ``work/publish/{version}/{rec}.json``: the receipt of a recording published into a release;
- ``work/report/``: the QA figures gathered for ``snakemake --report``;
- ``data/synthetic/{rec}/``: a synthetic recording's ``bag/``, ``truth.npz``, ``truth.json``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class WorkLayout:
    """The paths under the work directory ``root`` (the config's ``work_dir``)."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    def recording(self, rec: str) -> Path:
        return self.root / rec

    def ingest(self, rec: str) -> Path:
        return self.root / rec / "ingest"

    def sync(self, rec: str) -> Path:
        return self.root / rec / "sync.json"

    def sync_measured(self, rec: str) -> Path:
        """The recording's clocks as measured alone, before the rig session's drift."""
        return self.root / rec / "sync_measured.json"

    def aligned(self, rec: str) -> Path:
        return self.root / rec / "aligned"

    def render(self, rec: str) -> Path:
        return self.root / rec / "render"

    def export(self, rec: str) -> Path:
        return self.root / rec / "export"

    def qa(self, rec: str, figure: str) -> Path:
        """A stage's QA figure: ``event_rate``, ``sync``, ``valid_density``, ``preview_{cam}``."""
        return self.root / rec / "qa" / f"{figure}.png"

    def calibration(self, session: str) -> Path:
        return self.root / "calib" / session / "calibration.json"

    def overlay(self, session: str, cam: str) -> Path:
        return self.root / "calib" / session / f"overlay_{cam}.png"

    def publish_receipt(self, version: str, rec: str) -> Path:
        return self.root / "publish" / version / f"{rec}.json"

    def report(self, rec: str, figure: str) -> Path:
        return self.root / "report" / rec / f"{figure}.png"

    def release_report(self, version: str, figure: str) -> Path:
        return self.root / "report" / f"release_{version}" / f"{figure}.png"

    @property
    def raw_digests(self) -> Path:
        """The cache of raw recordings' digests, by stat."""
        return self.root / ".raw_digest"

    @property
    def baseline(self) -> Path:
        return self.root / "baseline"


@dataclass(frozen=True)
class SyntheticLayout:
    """The synthetic recordings' folders under ``root`` (``data/synthetic``)."""

    root: Path = Path("data/synthetic")

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    def bag(self, rec: str) -> Path:
        return self.root / rec / "bag"

    def truth_npz(self, rec: str) -> Path:
        return self.root / rec / "truth.npz"

    def truth_json(self, rec: str) -> Path:
        return self.root / rec / "truth.json"
