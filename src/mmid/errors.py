"""Errors the pipeline raises for bad input: each names the file, topic or row at fault."""


class MmidError(Exception):
    """Base class: a stage could not do its job, and says why."""


class ConfigError(MmidError):
    """config.yaml or sequences.tsv is invalid (names the key or the row)."""


class BagError(MmidError):
    """A recording cannot be read as it is (names the file, topic and position)."""


class SyncError(MmidError):
    """Clock synchronization found too little evidence (names the recording and the figure)."""


class CalibrationError(MmidError):
    """Extrinsic refinement failed or was refused."""


class ReleaseError(MmidError):
    """A release is incomplete or does not verify."""
