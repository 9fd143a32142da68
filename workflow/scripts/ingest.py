"""Thin wrapper of the ingest rule: the snakemake object to mmid.ingest.run_ingest_rule."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.ingest import run_ingest_rule  # noqa: E402

sm = snakemake  # noqa: F821
bag = sm.input.bag  # a recording, or the split files a row lists
bags = [Path(bag)] if isinstance(bag, str) else [Path(b) for b in bag]
run_ingest_rule(bags[0] if len(bags) == 1 else bags, Path(sm.output.ingest),
                Path(sm.output.qa), dict(sm.params.options), Path(sm.input.rig))
