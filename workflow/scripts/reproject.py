"""Thin wrapper of the reproject rule: the snakemake object to mmid.reproject.run_reproject."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.reproject import run_reproject  # noqa: E402

sm = snakemake  # noqa: F821
run_reproject(Path(sm.input.ingest), Path(sm.input.sync), Path(sm.input.calib),
              Path(sm.output.aligned), Path(sm.output.figure), dict(sm.params.options),
              list(sm.params.cameras))
