"""Thin wrapper of the synth rule: the snakemake object to mmid.synth.run_synth."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.synth import run_synth  # noqa: E402

sm = snakemake  # noqa: F821
run_synth(dict(sm.params.spec), Path(sm.input.rig), Path(sm.output.bag),
          Path(sm.output.truth_npz), Path(sm.output.truth_json))
