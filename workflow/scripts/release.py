"""Thin wrapper of the release rules: the snakemake object to mmid.release."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.release import gather_figures, release_data  # noqa: E402

sm = snakemake  # noqa: F821
if sm.rule == "qa_figures":
    gather_figures(list(sm.input), list(sm.output))
else:
    release_data(sm.params.version, dict(sm.params.rows), Path(sm.output.sums).parent,
                 dict(sm.params.options), dict(sm.params.config), sm.params.config_hash,
                 Path(sm.output.figure))
