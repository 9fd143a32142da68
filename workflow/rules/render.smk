# render: event representations for every sample window, per recording and event camera.


rule render:
    """work/{rec}/render/{cam}/: acc, sae, behi, tencode, eros, voxel .npy + meta.json."""
    input:
        ingest=f"{WORK}/{{rec}}/ingest",
        sync=f"{WORK}/{{rec}}/sync.json",
    output:
        render=directory(f"{WORK}/{{rec}}/render"),
        # gathered into the workflow's report by the release rules (qa_figures)
        previews=expand(f"{WORK}/{{{{rec}}}}/qa/preview_{{cam}}.png", cam=CAMERAS),
    params:
        options=CONFIG["render"],
        cameras=CAMERAS,
    log:
        "logs/render/{rec}.log",
    benchmark:
        "benchmarks/out/render/{rec}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/render.py"
