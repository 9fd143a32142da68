"""Thin wrapper of the sync rule: the snakemake object to mmid.sync.run_sync."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.sync import run_sync  # noqa: E402

sm = snakemake  # noqa: F821
run_sync(Path(sm.input.ingest), Path(sm.output.sync), Path(sm.output.qa),
         dict(sm.params.options), dict(sm.params.manual), Path(sm.input.rig))
