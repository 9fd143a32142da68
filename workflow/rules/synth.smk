# synth: the synthetic recordings of the sequence sheet (rows whose source is synth:<format>).
from mmid.rig import load_rig
from mmid.synth import rays_cast_millions
from mmid.synth.spec import row_spec


rule synth:
    """data/synthetic/{rec}/: the recording's bag (as the real drivers write it) and its truth."""
    input:
        rig=RIG,
    output:
        bag=directory(SYN.bag("{rec}")),
        truth_npz=SYN.truth_npz("{rec}"),
        truth_json=SYN.truth_json("{rec}"),
    params:
        # config["synth"] merged with the row's synthesis fields (source gives the bag format)
        spec=lambda w: row_spec(CONFIG["synth"], SEQ[w.rec], w.rec),
    log:
        "logs/synth/{rec}.log",
    benchmark:
        "benchmarks/out/synth/{rec}.tsv"
    threads: RESOURCES["synth"].threads
    resources:
        mem_mb=mem_mb("synth"),
        # scaled to the rays the recording casts (mmid.synth.rays_cast_millions)
        runtime=lambda w: RESOURCES["synth"].runtime_for(
            rays_cast_millions(row_spec(CONFIG["synth"], SEQ[w.rec], w.rec), load_rig(RIG))),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/synth.py"
