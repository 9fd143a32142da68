"""Thin wrapper of the ingest rule: the snakemake object to mmid.ingest.run_ingest."""
from mmid.runtime import limit_threads, setup_logging

setup_logging(snakemake.log[0])  # noqa: F821 - injected by Snakemake
limit_threads(snakemake.threads)  # noqa: F821

from pathlib import Path  # noqa: E402

from mmid.ingest import merge_topics, plot_event_rate, run_ingest  # noqa: E402

sm = snakemake  # noqa: F821
options = dict(sm.params.options)
options.pop("recording_topics", None)
options["topics"] = merge_topics(options["topics"], dict(sm.params.topics))
options["required_streams"] = list(sm.params.required)
out = Path(sm.output.ingest)
run_ingest(Path(sm.input.bag), out, options)
plot_event_rate(out, Path(sm.output.qa))
