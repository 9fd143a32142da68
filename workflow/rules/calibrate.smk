# calibrate: one calibration per rig session (recordings sharing a mounting).


rule calibrate:
    """work/calib/{session}/calibration.json: refined extrinsics of the event cameras."""
    input:
        ingest=lambda w: [W.ingest(r) for r in recs_of_session(w.session)],
        sync=lambda w: [W.sync(r) for r in recs_of_session(w.session)],
        rig=RIG,
    output:
        calib=W.calibration("{session}"),
        # gathered into the workflow's report by the release rules (qa_figures)
        figures=[W.overlay("{session}", cam) for cam in CAMERAS],
    params:
        options=CONFIG["calibrate"],
        cameras=CAMERAS,
    log:
        "logs/calibrate/{session}.log",
    benchmark:
        "benchmarks/out/calibrate/{session}.tsv"
    threads: RESOURCES["calibrate"].threads
    resources:
        mem_mb=mem_mb("calibrate"),
        runtime=runtime("calibrate"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/calibrate.py"
