"""Thin wrapper of the export and publish rules: the snakemake object to mmid.export."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0], inputs=snakemake.input)  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.export import export_recording, publish_with_receipt  # noqa: E402

sm = snakemake  # noqa: F821
if sm.rule == "publish":
    publish_with_receipt(sm.wildcards.rec, Path(sm.input[0]), sm.params.dst, Path(sm.output[0]))
else:
    bag = sm.input.bag  # a recording, or the split files a row lists
    bags = [Path(bag)] if isinstance(bag, str) else [Path(b) for b in bag]
    export_recording(
        sm.wildcards.rec, dict(sm.params.row), Path(sm.input.ingest), Path(sm.input.sync),
        Path(sm.input.calib), None, Path(sm.input.render),
        bags[0] if len(bags) == 1 else bags, Path(sm.output[0]),
        {**sm.params.options, "digest_cache": sm.params.digest_cache}, list(sm.params.cameras),
    )
