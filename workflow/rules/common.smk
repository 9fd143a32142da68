# Loads and validates the config and the sequence sheet; path helpers shared by every rule file.
from pathlib import Path

from mmid.config import is_synthetic, load_sequences, resolve_config
from mmid.export import raw_digest
from mmid.formats.sample_layout import sample_options
from mmid.formats.work_layout import SyntheticLayout, WorkLayout

# Resolved (validated, defaults filled in) and hashed once; every rule takes its section.
RESOLVED = resolve_config(config)
CONFIG, CONFIG_HASH = RESOLVED.values, RESOLVED.hash
# What a sample file holds (the export section's say, the render rule's params), checked
# before any job runs; normalised, so a setting without effect (the deflate level when
# nothing is deflated) renders nothing again.
SAMPLE_OPTIONS = sample_options(CONFIG["export"], CONFIG["render"]["representations"])
# Raw bag paths are relative to the working directory, like every other path of the workflow.
SEQ = load_sequences(CONFIG["sequences"], root=".")
RECS = list(SEQ)
RELEASED = [r for r in RECS if r not in CONFIG["release"]["exclude"]]
WORK = CONFIG["work_dir"]
RELEASE_DIR = CONFIG["release_dir"]
VERSION = CONFIG["version"]
CAMERAS = CONFIG["cameras"]
RELEASE = f"{RELEASE_DIR}/{VERSION}"
RIG = CONFIG["calibration"]
# Where every intermediate goes (mmid.formats.work_layout): rules name their files through it,
# with the wildcards as arguments.
W = WorkLayout(WORK)
SYN = SyntheticLayout()

wildcard_constraints:
    rec="|".join(RECS) if RECS else "[^/]+",
    cam="davis|evk4",
    session="[A-Za-z0-9][A-Za-z0-9_-]*",


def bag_input(wildcards):
    """The raw recording of a row: its bag path, or the synthetic bag directory."""
    row = SEQ[wildcards.rec]
    if is_synthetic(row):
        return SYN.bag(wildcards.rec)
    return row["source"]


def raw_input(wildcards):
    """The raw recording as a rule input, tracked by content rather than modification time.

    A raw bag's mtime is ignored (touching it rebuilds nothing) and its content enters the
    jobs through the raw_sha256 param instead. Synthetic bags are the workflow's own outputs
    and are tracked like any other file.
    """
    path = bag_input(wildcards)
    return path if is_synthetic(SEQ[wildcards.rec]) else ancient(path)


def raw_sha256(wildcards):
    """Content digest of a raw recording (cached by stat under work/.raw_digest)."""
    if is_synthetic(SEQ[wildcards.rec]):
        return "synthetic"
    return raw_digest(Path(bag_input(wildcards)), W.raw_digests)["sha256"]


def session_of(rec):
    """Recordings that share a mounting share one calibration (the row's rig_session)."""
    return SEQ[rec].get("rig_session", rec)


def recs_of_session(session):
    return [r for r in RECS if session_of(r) == session]


SESSIONS = sorted({session_of(r) for r in RECS})
