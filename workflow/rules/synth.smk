# synth: the synthetic recordings of the sequence sheet (rows whose source is synth:<format>).


rule synth:
    """data/synthetic/{rec}/: the recording's bag (as the real drivers write it) and its truth."""
    input:
        rig=RIG,
    output:
        bag=directory(SYN.bag("{rec}")),
        truth_npz=SYN.truth_npz("{rec}"),
        truth_json=SYN.truth_json("{rec}"),
    params:
        spec=synth_spec,
    log:
        "logs/synth/{rec}.log",
    benchmark:
        "benchmarks/out/synth/{rec}.tsv"
    threads: RESOURCES["synth"].threads
    resources:
        mem_mb=mem_mb("synth"),
        runtime=synth_runtime,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/synth.py"
