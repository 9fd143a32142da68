"""Thin wrapper of the export and publish rules: the snakemake object to mmid.export."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.export import export_recording, publish_recording  # noqa: E402
from mmid.formats.files import write_json  # noqa: E402

sm = snakemake  # noqa: F821
if sm.rule == "publish":
    n = publish_recording(Path(sm.input[0]), Path(sm.params.dst))
    write_json(sm.output[0], {"recording": sm.wildcards.rec, "published": sm.params.dst,
                              "files": n})
else:
    rec = sm.wildcards.rec
    export_recording(
        rec, dict(sm.params.row), Path(sm.input.ingest), Path(sm.input.sync),
        Path(sm.input.calib), Path(sm.input.aligned), Path(sm.input.render),
        Path(sm.input.bag), Path(sm.output[0]),
        {**sm.params.options, "digest_cache": sm.params.digest_cache}, list(sm.params.cameras),
    )
