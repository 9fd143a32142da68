# reproject: D435i depth and RGB into each event camera, per recording.


rule reproject:
    """work/{rec}/aligned/{cam}/: depth.npy, rgb.npy, samples.parquet per event camera."""
    input:
        ingest=W.ingest("{rec}"),
        sync=W.sync("{rec}"),
        calib=lambda w: W.calibration(session_of(w.rec)),
    output:
        # 2.3 GB a native 10.7-s recording, read by render alone (which keeps the samples'
        # table for export): removed once it has (snakemake --notemp keeps it); rendering
        # again (a render option changed) reprojects again first
        aligned=temp(directory(W.aligned("{rec}"))),
        # gathered into the workflow's report by the release rules (qa_figures)
        figure=W.qa("{rec}", "valid_density"),
    params:
        options=CONFIG["reproject"],
        cameras=CAMERAS,
    log:
        "logs/reproject/{rec}.log",
    benchmark:
        "benchmarks/out/reproject/{rec}.tsv"
    threads: RESOURCES["reproject"].threads
    resources:
        mem_mb=mem_mb("reproject"),
        runtime=runtime("reproject"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/reproject.py"
