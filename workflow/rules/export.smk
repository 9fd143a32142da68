# export: one recording's version-independent release folder, then its publication.


rule export:
    """work/{rec}/export/: every released file of one recording, in the reference clock."""
    input:
        ingest=f"{WORK}/{{rec}}/ingest",
        sync=f"{WORK}/{{rec}}/sync.json",
        calib=lambda w: f"{WORK}/calib/{session_of(w.rec)}/calibration.json",
        aligned=f"{WORK}/{{rec}}/aligned",
        render=f"{WORK}/{{rec}}/render",
        bag=raw_input,
    output:
        directory(f"{WORK}/{{rec}}/export"),
    params:
        row=lambda w: {k: v for k, v in SEQ[w.rec].items() if k != "split"},
        options=CONFIG["export"],
        cameras=CAMERAS,
        digest_cache=f"{WORK}/.raw_digest",
        raw_sha256=raw_sha256,
    log:
        "logs/export/{rec}.log",
    benchmark:
        "benchmarks/out/export/{rec}.tsv"
    threads: 1
    resources:
        mem_mb=2048,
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
        f"{WORK}/{{rec}}/export",
    output:
        f"{WORK}/publish/{VERSION}/{{rec}}.json",
    params:
        dst=f"{RELEASE}/recordings/{{rec}}",
    log:
        f"logs/publish/{VERSION}/{{rec}}.log",
    threads: 1
    resources:
        mem_mb=256,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/export.py"
