# render: event representations for every sample window, per recording and event camera,
# written with the reprojected depth and RGB as the release's sample files.


rule render:
    """work/{rec}/render/{cam}/: {i:06d}.npz sample files + files.json + meta.json."""
    input:
        ingest=W.ingest("{rec}"),
        sync=W.sync("{rec}"),
        aligned=W.aligned("{rec}"),
    output:
        render=directory(W.render("{rec}")),
        # gathered into the workflow's report by the release rules (qa_figures)
        previews=[W.qa("{rec}", f"preview_{cam}") for cam in CAMERAS],
    params:
        options=CONFIG["render"],
        # the export options that decide what a sample file holds (not the others: changing
        # the events' zstd level must not render again)
        samples=SAMPLE_OPTIONS,
        cameras=CAMERAS,
    log:
        "logs/render/{rec}.log",
    benchmark:
        "benchmarks/out/render/{rec}.tsv"
    threads: RESOURCES["render"].threads
    resources:
        mem_mb=mem_mb("render"),
        runtime=runtime("render"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/render.py"
