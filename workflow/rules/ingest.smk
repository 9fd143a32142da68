# ingest: a recording's bag to work/{rec}/ingest/ (events, IMU, frames, camera_info, report).
from mmid.ingest.stage import recording_options


rule ingest:
    """work/{rec}/ingest/: every event, frame and IMU sample of the bag, in each sensor's clock."""
    input:
        bag=raw_input,
        # camera_info is checked against the rig (ingest.policies.camera_info_mismatch)
        rig=RIG,
    output:
        ingest=directory(W.ingest("{rec}")),
        # gathered into snakemake --report by the release rules
        qa=W.qa("{rec}", "event_rate"),
    params:
        raw_sha256=raw_sha256,
        # the section with this recording's own topic overrides merged per stream onto the
        # mapping; the configured event cameras and the D435i streams required
        options=lambda w: recording_options(CONFIG["ingest"], w.rec, CAMERAS),
    log:
        "logs/ingest/{rec}.log",
    benchmark:
        "benchmarks/out/ingest/{rec}.tsv"
    threads: RESOURCES["ingest"].threads
    resources:
        mem_mb=mem_mb("ingest"),
        runtime=runtime("ingest"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/ingest.py"
