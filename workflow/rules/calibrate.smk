# calibrate: one calibration per rig session (recordings sharing a mounting).


rule calibrate:
    """work/calib/{session}/calibration.json: refined extrinsics of the event cameras."""
    input:
        ingest=lambda w: expand(f"{WORK}/{{rec}}/ingest", rec=recs_of_session(w.session)),
        sync=lambda w: expand(f"{WORK}/{{rec}}/sync.json", rec=recs_of_session(w.session)),
        rig=RIG,
    output:
        calib=f"{WORK}/calib/{{session}}/calibration.json",
        # gathered into the workflow's report by the release rules (qa_figures)
        figures=expand(f"{WORK}/calib/{{{{session}}}}/overlay_{{cam}}.png", cam=CAMERAS),
    params:
        options=CONFIG["calibrate"],
        cameras=CAMERAS,
    log:
        "logs/calibrate/{session}.log",
    benchmark:
        "benchmarks/out/calibrate/{session}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/calibrate.py"
