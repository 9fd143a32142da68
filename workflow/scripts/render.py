"""Thin wrapper of the render rule: the snakemake object to mmid.render.run_render_rule."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.render import run_render_rule  # noqa: E402

sm = snakemake  # noqa: F821
run_render_rule(Path(sm.input.ingest), Path(sm.input.sync), Path(sm.input.aligned),
                Path(sm.output.render), [Path(p) for p in sm.output.previews],
                dict(sm.params.options), list(sm.params.cameras), dict(sm.params.samples))
