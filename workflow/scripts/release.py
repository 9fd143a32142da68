"""Thin wrapper of the release rules: the snakemake object to mmid.release."""
from mmid.runtime import input_size_mb, limit_threads, log_job_size, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.formats.release_layout import RECORDINGS  # noqa: E402
from mmid.release import gather_figures, release_data  # noqa: E402

sm = snakemake  # noqa: F821
# the job's size: release_data reads the release's recordings, not its inputs (the receipts)
log_job_size(input_size_mb(sm.input if sm.rule == "qa_figures"
                           else [Path(sm.output.sums).parent / RECORDINGS]))
if sm.rule == "qa_figures":
    gather_figures(list(sm.input), list(sm.output))
else:
    release_data(sm.params.version, dict(sm.params.rows), Path(sm.output.sums).parent,
                 dict(sm.params.options), dict(sm.params.config), sm.params.config_hash,
                 Path(sm.output.figure))
