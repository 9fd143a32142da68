"""Thin wrapper of the ingest rule: the snakemake object to mmid.ingest.run_ingest_rule."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.ingest import run_ingest_rule  # noqa: E402

sm = snakemake  # noqa: F821
run_ingest_rule(Path(sm.input.bag), Path(sm.output.ingest), Path(sm.output.qa),
                dict(sm.params.options))
