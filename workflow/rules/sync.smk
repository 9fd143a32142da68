# sync: every sensor clock of a recording mapped onto the D435i (reference) clock.
from mmid.sync import manual_offsets


rule sync:
    """work/{rec}/sync_measured.json: DAVIS by gyro-norm correlation, EVK4 by event-rate
    correlation, each recording alone."""
    input:
        ingest=W.ingest("{rec}"),
        # the mounting: the EVK4's event-rate route takes the view both cameras share
        rig=RIG,
    output:
        sync=W.sync_measured("{rec}"),
        # gathered into snakemake --report by the release rules
        qa=W.qa("{rec}", "sync"),
    params:
        options=CONFIG["sync"],
        # a manual offset (µs) from the sequence sheet replaces the estimate; empty = estimate
        manual=lambda w: manual_offsets(SEQ[w.rec]),
    log:
        "logs/sync/{rec}.log",
    benchmark:
        "benchmarks/out/sync/{rec}.tsv"
    threads: RESOURCES["sync"].threads
    resources:
        mem_mb=mem_mb("sync"),
        runtime=runtime("sync"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/sync.py"


rule sync_session:
    """work/{rec}/sync.json: the recording's clocks with the drift of its rig session (the
    released recordings sharing its rig_session, and itself; alone, as measured)."""
    input:
        measured=lambda w: [W.sync_measured(r)
                            for r in recs_of_session(session_of(w.rec), w.rec)],
    output:
        sync=W.sync("{rec}"),
    params:
        options=CONFIG["sync"],
        # the recordings of input.measured, in its order
        recs=lambda w: recs_of_session(session_of(w.rec), w.rec),
    log:
        "logs/sync_session/{rec}.log",
    benchmark:
        "benchmarks/out/sync_session/{rec}.tsv"
    threads: RESOURCES["sync_session"].threads
    resources:
        mem_mb=mem_mb("sync_session"),
        runtime=runtime("sync_session"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/sync_session.py"
