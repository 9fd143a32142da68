"""Thin wrapper of the sync_session rule: the snakemake object to
mmid.sync.run_session_sync."""
from mmid.runtime import setup_logging

setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: F821 - injected by Snakemake

from pathlib import Path  # noqa: E402

from mmid.sync import run_session_sync  # noqa: E402

sm = snakemake  # noqa: F821
run_session_sync(sm.wildcards.rec, dict(zip(sm.params.recs, map(Path, sm.input.measured),
                                            strict=True)),
                 Path(sm.output.sync), dict(sm.params.options))
