# synth: the synthetic recordings of the sequence sheet (rows whose source is synth:<format>).


rule synth:
    """data/synthetic/{rec}/: the recording's bag (as the real drivers write it) and its truth."""
    input:
        rig=RIG,
    output:
        bag=directory("data/synthetic/{rec}/bag"),
        truth_npz="data/synthetic/{rec}/truth.npz",
        truth_json="data/synthetic/{rec}/truth.json",
    params:
        # config["synth"] merged with the row's synthesis fields (source gives the bag format)
        spec=lambda w: {
            **CONFIG["synth"],
            **{k: v for k, v in SEQ[w.rec].items()
               if k in ("seed", "environment", "lighting", "source", "evk4_driver", "rig_session")},
            "id": w.rec,
        },
    log:
        "logs/synth/{rec}.log",
    benchmark:
        "benchmarks/out/synth/{rec}.tsv"
    threads: 1
    resources:
        mem_mb=3000,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/synth.py"
