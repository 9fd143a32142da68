"""Thin wrapper of the synth rule: the snakemake object to mmid.synth.run_synth."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.rig import load_rig  # noqa: E402
from mmid.runtime import log_job_size  # noqa: E402
from mmid.synth import rays_cast_millions, run_synth  # noqa: E402

sm = snakemake  # noqa: F821
spec = dict(sm.params.spec)
# the job's size, which the rule's cluster runtime scales by (mmid.cluster.resources)
log_job_size(rays_cast_millions(spec, load_rig(Path(sm.input.rig))))
run_synth(spec, Path(sm.input.rig), Path(sm.output.bag), Path(sm.output.truth_npz),
          Path(sm.output.truth_json))
