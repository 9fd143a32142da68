# sync: every sensor clock of a recording mapped onto the D435i (reference) clock.


rule sync:
    """work/{rec}/sync.json: DAVIS by gyro-norm correlation, EVK4 by event-rate correlation."""
    input:
        ingest=f"{WORK}/{{rec}}/ingest",
    output:
        sync=f"{WORK}/{{rec}}/sync.json",
        # gathered into snakemake --report by the release rules
        qa=f"{WORK}/{{rec}}/qa/sync.png",
    params:
        options=CONFIG["sync"],
        # a manual offset (µs) from the sequence sheet replaces the estimate; empty = estimate
        manual=lambda w: {"davis": SEQ[w.rec].get("davis_offset_us"),
                          "evk4": SEQ[w.rec].get("evk4_offset_us")},
    log:
        "logs/sync/{rec}.log",
    benchmark:
        "benchmarks/out/sync/{rec}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/sync.py"
