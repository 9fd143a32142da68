"""Thin wrapper of the calibrate rule: the snakemake object to mmid.calibrate.run_calibrate."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.calibrate import run_calibrate  # noqa: E402

sm = snakemake  # noqa: F821
out = Path(sm.output.calib)
run_calibrate([Path(p) for p in sm.input.ingest], [Path(p) for p in sm.input.sync],
              Path(sm.input.rig), out, Path(sm.output.figures[0]).parent,
              dict(sm.params.options), list(sm.params.cameras))
