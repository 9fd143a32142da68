from mmid.runtime import setup_logging; setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: E702, F821, I001

from pathlib import Path  # noqa: E402

from mmid.baseline import run_baseline_rule  # noqa: E402

sm = snakemake  # noqa: F821
# torch uses the configured thread count, not the scheduler's (possibly smaller) grant: the
# reduction order, hence the bytes of the results, must not depend on --cores.
run_baseline_rule(Path(sm.params.release), Path(sm.params.out_dir), dict(sm.params.section),
                  list(sm.params.cameras), Path(sm.params.work_dir))
