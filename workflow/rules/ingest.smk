# ingest: a recording's bag to work/{rec}/ingest/ (events, IMU, frames, camera_info, report).


rule ingest:
    """work/{rec}/ingest/: every event, frame and IMU sample of the bag, in each sensor's clock."""
    input:
        bag=raw_input,
    output:
        ingest=directory(f"{WORK}/{{rec}}/ingest"),
        # gathered into snakemake --report by the release rules
        qa=f"{WORK}/{{rec}}/qa/event_rate.png",
    params:
        raw_sha256=raw_sha256,
        options=CONFIG["ingest"],
        # this recording's own topic overrides, merged per stream onto the mapping
        topics=lambda w: CONFIG["ingest"]["recording_topics"].get(w.rec, {}),
        # the pipeline needs the configured event cameras and the D435i streams
        required=lambda w: sorted(set(CONFIG["ingest"]["required_streams"]) | set(CAMERAS)
                                  | {"d435i_color", "d435i_depth", "d435i_imu"}),
    log:
        "logs/ingest/{rec}.log",
    benchmark:
        "benchmarks/out/ingest/{rec}.tsv"
    threads: 2
    resources:
        mem_mb=1500,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/ingest.py"
