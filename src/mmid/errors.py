"""Errors mmid raises for bad input: each names the file, topic or row at fault.

Two axes, so a caller can catch either:
- the **stage** that failed (``ConfigError``, ``BagError``, ``SyncError``, ``CalibrationError``,
  ``ReprojectError``, ``RenderError``, ``ReleaseError``), as before;
- the **kind** of failure (``BadInput``, ``Unsupported``, ``QualityGateFailed``,
  ``Incomplete``, ``ChecksumMismatch``, ``MissingDependency``, ``CpuLevelUnmet``,
  ``DiskFull``).

The concrete classes are both, e.g. ``BagCorrupt(BagError, BadInput)``. Code decides on
the class, never on the message text; the message is for the person reading the log.
"""

from __future__ import annotations


class MmidError(Exception):
    """Base class: a stage could not do its job, and says why."""


# --- kinds of failure -------------------------------------------------------------------

class BadInput(MmidError):
    """An input file, row or value is malformed, corrupt or out of range."""


class Unsupported(MmidError):
    """The input is well formed but in a layout, type or encoding mmid does not read."""


class QualityGateFailed(MmidError):
    """The evidence was too weak for a result to be trusted (weak sync, refused calibration)."""


class Incomplete(MmidError):
    """Something that must be there is missing (a file, a stream, a member, a split)."""


class ChecksumMismatch(MmidError):
    """A file's bytes are not the ones its checksum records."""


class MissingDependency(MmidError):
    """A command needs an optional extra that is not installed (names the extra)."""


class CpuLevelUnmet(MmidError):
    """This process would not make the bytes every other machine makes: the CPU lacks the
    level mmid holds its libraries to, or a library was loaded before it was held
    (``mmid.cpu_level``; names the flag or the library)."""


class DiskFull(MmidError):
    """The file system ran out of space (or quota) while an output was written (names the
    output and the file system); nothing of that output is left behind."""


# --- stages -------------------------------------------------------------------------------

class IntermediateError(MmidError):
    """A stage's own output under work/ does not read back as its layout says (damaged or
    removed by hand): rebuild it (names the file)."""


class ConfigError(BadInput):
    """config.yaml or sequences.tsv is invalid (names the key or the row)."""


class SynthUnsupported(ConfigError, Unsupported):
    """A synthetic row asks for something the synthetic world cannot make yet (names the row
    and what it asked for)."""


class BagError(MmidError):
    """A recording cannot be read as it is (names the file, topic and position)."""


class SyncError(MmidError):
    """Clock synchronization could not map a clock (names the recording and the figure)."""


class CalibrationError(MmidError):
    """Extrinsic refinement failed or was refused."""


class ReprojectError(MmidError):
    """Depth or colour could not be reprojected into an event camera."""


class RenderError(MmidError):
    """Event representations could not be rendered into samples."""


class ReleaseError(MmidError):
    """A release is incomplete or does not verify."""


# --- stage x kind -------------------------------------------------------------------------

class BagCorrupt(BagError, BadInput):
    """A bag, topic or message cannot be decoded: truncated, damaged, inconsistent."""


class BagUnsupported(BagError, Unsupported):
    """A bag's container, message type or encoding is one mmid does not read."""


class BagIncomplete(BagError, Incomplete):
    """A file or stream the recording needs is missing or empty."""


class IngestConfigError(BagError, ConfigError):
    """The ingest settings cannot map the bag's topics (an unknown stream kind, a malformed
    split-IMU candidate)."""


class SyncEvidenceWeak(SyncError, QualityGateFailed):
    """The clock evidence failed the quality gate (names the figures that failed)."""


class SyncInputError(SyncError, BadInput):
    """The ingested streams cannot be synchronized as they are (e.g. a clock jump)."""


class CalibrationRefused(CalibrationError, QualityGateFailed):
    """The visual alignment did not improve on, or strayed too far from, the rig's prior."""


class CalibrationInputError(CalibrationError, BadInput):
    """The calibration's inputs (rig file, frames, events) cannot be used as they are."""


class ReprojectInputError(ReprojectError, BadInput):
    """The depth, colour or camera inputs of reprojection cannot be used as they are."""


class RenderInputError(RenderError, BadInput):
    """The events or windows given to render cannot be used as they are."""


class ReleaseIncomplete(ReleaseError, Incomplete):
    """A release lacks a file, split, recording or member it should hold."""


class ReleaseCorrupt(ReleaseError, BadInput):
    """A release file is there but malformed (a damaged sample, a bad manifest)."""


class ReleaseChecksumMismatch(ReleaseError, ChecksumMismatch):
    """A release file does not match SHA256SUMS."""


class ExportInputError(ReleaseError, BadInput):
    """The intermediates export reads cannot be used as they are (unsorted events, a frame
    count that disagrees with its index, samples rendered under other options)."""


class ReleaseConfigError(ReleaseError, ConfigError):
    """The release settings or the sequence sheet's release columns are invalid (a split pin,
    fractions that sum to nothing)."""


class RenderInputMissing(RenderError, Incomplete):
    """A file render reads is missing: a camera's event store, an aligned array."""


class ReleaseSelectionError(ReleaseError, BadInput):
    """A split, camera or modality asked of a release is not one it has (names it and what
    the release has)."""


class ClusterUnfit(ConfigError):
    """The cluster cannot take the workflow's jobs as asked: its controller unreachable, a
    partition or account it lacks, a job larger than its partition's nodes, or a resources
    table that is malformed (names the job or rule, the setting and what the cluster has)."""


class ClusterSetupError(MmidError):
    """The single-node test cluster (mmid.cluster.testbed) could not be started, used or
    stopped: not root, a package missing, a daemon that did not come up (names it and its
    log)."""


class IntermediateCorrupt(IntermediateError, BadInput):
    """An intermediate file that does not decode (a recorded frame, a table's schema)."""


class IntermediateMissing(IntermediateError, Incomplete):
    """An intermediate file a stage needs is not there."""
