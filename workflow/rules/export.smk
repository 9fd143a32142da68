# export: one recording's version-independent release folder, then its publication.


rule export:
    """work/{rec}/export/: every released file of one recording, in the reference clock."""
    input:
        ingest=W.ingest("{rec}"),
        sync=W.sync("{rec}"),
        calib=lambda w: W.calibration(session_of(w.rec)),
        # not the aligned arrays (temp): render keeps the samples' table export reads
        render=W.render("{rec}"),
        bag=raw_input,
    output:
        directory(W.export("{rec}")),
    params:
        row=lambda w: {k: v for k, v in SEQ[w.rec].items() if k != "split"},
        options=CONFIG["export"],
        cameras=CAMERAS,
        digest_cache=W.raw_digests,
        raw_sha256=raw_sha256,
    log:
        "logs/export/{rec}.log",
    benchmark:
        "benchmarks/out/export/{rec}.tsv"
    threads: RESOURCES["export"].threads
    resources:
        mem_mb=mem_mb("export"),
        runtime=runtime("export"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/export.py"


rule publish:
    """release/{version}/recordings/{rec}/: hard links to the recording's export folder.

    The output is a small receipt outside the release: a directory() output there would get
    Snakemake's .snakemake_timestamp, a file the release's checksums do not list.
    """
    input:
        W.export("{rec}"),
    output:
        W.publish_receipt(VERSION, "{rec}"),
    params:
        dst=f"{RELEASE}/recordings/{{rec}}",
    log:
        f"logs/publish/{VERSION}/{{rec}}.log",
    benchmark:
        f"benchmarks/out/publish/{VERSION}/{{rec}}.tsv"
    threads: RESOURCES["publish"].threads
    resources:
        mem_mb=mem_mb("publish"),
        runtime=runtime("publish"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/export.py"
