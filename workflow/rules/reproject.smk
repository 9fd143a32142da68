# reproject: D435i depth and RGB into each event camera, per recording.


rule reproject:
    """work/{rec}/aligned/{cam}/: depth.npy, rgb.npy, samples.parquet per event camera."""
    input:
        ingest=f"{WORK}/{{rec}}/ingest",
        sync=f"{WORK}/{{rec}}/sync.json",
        calib=lambda w: f"{WORK}/calib/{session_of(w.rec)}/calibration.json",
    output:
        aligned=directory(f"{WORK}/{{rec}}/aligned"),
        # gathered into the workflow's report by the release rules (qa_figures)
        figure=f"{WORK}/{{rec}}/qa/valid_density.png",
    params:
        options=CONFIG["reproject"],
        cameras=CAMERAS,
    log:
        "logs/reproject/{rec}.log",
    benchmark:
        "benchmarks/out/reproject/{rec}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/reproject.py"
