"""Thin wrapper of the release rules: the snakemake object to mmid.release."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

from mmid.formats.files import atomic_path  # noqa: E402
from mmid.release import build_release, stats_figure  # noqa: E402

sm = snakemake  # noqa: F821
if sm.rule == "qa_figures":
    for src, dst in zip(sm.input, sm.output, strict=True):
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)
else:
    out_dir = Path(sm.output.sums).parent  # release/{version}/
    build_release(sm.params.version, dict(sm.params.rows), out_dir / "recordings", out_dir,
                  dict(sm.params.options), dict(sm.params.config))
    stats_figure(Path(sm.output.stats_json), Path(sm.output.figure))
