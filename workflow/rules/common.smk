# Loads and validates the config and the sequence sheet; path helpers shared by every rule file.
import os
import tempfile
from functools import cache
from pathlib import Path

from mmid.cpu_level import pin_environment

# Every job's libraries held to one CPU level, so that every machine makes the same bytes
# (mmid.cpu_level): set in this process before anything imports numpy; each job inherits it.
pin_environment()

from mmid.buildlock import claim_workdir, note_build
from mmid.cluster import check_slurm, job_requests, load_resources, retry_mem_mb
from mmid.config import is_synthetic, load_sequences, resolve_config, source_files
from mmid.export import raw_digest
from mmid.formats.sample_layout import sample_options
from mmid.formats.work_layout import SyntheticLayout, WorkLayout
from mmid.runtime import input_size_mb
from mmid.rig import load_rig
from mmid.synth import rays_cast_millions
from mmid.synth.spec import row_spec

# A build killed outright (SIGKILL, a power loss) leaves Snakemake's lock files, and the same
# command would be refused although nothing runs. The main process holds the directory for its
# life and clears lock files only where no build of it is alive (mmid.buildlock).
if workflow.is_main_process:
    claim_workdir(".")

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
# Each rule's threads, mem_mb and runtime, measured on a local build (workflow/resources.yaml,
# written by tools/resources_from_benchmarks.py; docs/cluster.md): one table, not numbers in
# the rule files.
RESOURCES = load_resources(workflow.source_path("../resources.yaml"))


def mem_mb(rule):
    """The rule's measured memory; a retried job (a second attempt) gets twice as much."""
    first = RESOURCES[rule].mem_mb
    return lambda wildcards, attempt: retry_mem_mb(first, attempt)


def runtime(rule, sized_by=None):
    """The rule's wall time for each job: the measured rate scaled to the size of the job's
    inputs, never less than the table's (mmid.cluster.resources). Snakemake evaluates it again
    once the inputs exist, before the job is submitted; until then it is the table's.
    ``sized_by(wildcards, input)`` names what sizes the job where its inputs are not what it
    reads (the job's script logs the size of the same paths)."""
    entry = RESOURCES[rule]
    paths = sized_by or (lambda wildcards, input: input)
    return lambda wildcards, input: entry.runtime_for(input_size_mb(paths(wildcards, input)))


def synth_spec(wildcards):
    """config["synth"] merged with the row's synthesis fields (source gives the bag format)."""
    return row_spec(CONFIG["synth"], SEQ[wildcards.rec], wildcards.rec)


@cache
def synth_rig():
    """The rig, read once for every synth job's runtime (not once a job and evaluation)."""
    return load_rig(RIG)


def synth_runtime(wildcards):
    """A synth job's wall time, scaled to the rays its recording casts (rays_cast_millions)."""
    return RESOURCES["synth"].runtime_for(rays_cast_millions(synth_spec(wildcards), synth_rig()))


# Inside a cluster job the stage's tool caches (matplotlib's font list) go to the job's own
# scratch, not to a home directory the node may not share or many jobs write at once.
if workflow.remote_exec:
    os.environ.setdefault("MPLCONFIGDIR", os.path.join(tempfile.gettempdir(), "matplotlib"))


onstart:
    # Who runs the jobs, so a rerun after a crash knows whether they died with this process.
    note_build(".", "local" if workflow.local_exec else workflow.executor_plugin.name)
    # On a SLURM cluster: every job's partition, account and size checked against the
    # cluster before the first is submitted; a misfit stops here with its name.
    if workflow.executor_plugin is not None and workflow.executor_plugin.name == "slurm":
        check_slurm(job_requests(workflow.dag.needrun_jobs()),
                    check_accounts=not workflow.executor_settings.no_account)


wildcard_constraints:
    rec="|".join(RECS) if RECS else "[^/]+",
    cam="davis|evk4",
    session="[A-Za-z0-9][A-Za-z0-9_-]*",


def bag_input(wildcards):
    """The raw recording of a row: its bag path (or the list of its split files), or the
    synthetic bag directory."""
    row = SEQ[wildcards.rec]
    if is_synthetic(row):
        return SYN.bag(wildcards.rec)
    files = source_files(row)
    return files[0] if len(files) == 1 else files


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
    bag = bag_input(wildcards)
    return raw_digest([Path(b) for b in bag] if isinstance(bag, list) else Path(bag),
                      W.raw_digests)["sha256"]


def session_of(rec):
    """Recordings that share a mounting share one calibration (the row's rig_session)."""
    return SEQ[rec].get("rig_session", rec)


def recs_of_session(session, rec=None):
    """The session's recordings its drift and calibration are pooled over: the released ones.

    An excluded recording (release.exclude) leaves its session, so one that sync or
    calibration refused stops blocking its session mates once it is excluded. Asked for by
    name, an excluded recording still builds: ``rec`` adds it to the drift's pool for its own
    sync.json alone, and its calibration is the session's, made without it. A session whose
    every recording is excluded keeps them all.
    """
    members = [r for r in RELEASED if session_of(r) == session] \
        or [r for r in RECS if session_of(r) == session]
    if rec is not None and rec not in members:
        members = sorted([*members, rec], key=RECS.index)
    return members


SESSIONS = sorted({session_of(r) for r in RECS})
