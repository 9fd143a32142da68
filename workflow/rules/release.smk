# release: the release-wide aggregates and the report figures.
# Release-wide settings (version, splits, card, license) reach only these rules.


rule qa_figures:
    """Per recording, the other stages' QA figures, gathered for snakemake --report."""
    input:
        event_rate=f"{WORK}/{{rec}}/qa/event_rate.png",
        sync=f"{WORK}/{{rec}}/qa/sync.png",
        valid_density=f"{WORK}/{{rec}}/qa/valid_density.png",
        overlay=lambda w: expand(
            f"{WORK}/calib/{session_of(w.rec)}/overlay_{{cam}}.png", cam=CAMERAS
        ),
        preview=expand(f"{WORK}/{{{{rec}}}}/qa/preview_{{cam}}.png", cam=CAMERAS),
    output:
        event_rate=report(
            f"{WORK}/report/{{rec}}/event_rate.png",
            caption="../report/event_rate.rst",
            category="{rec}",
            subcategory="ingest",
        ),
        sync=report(
            f"{WORK}/report/{{rec}}/sync.png",
            caption="../report/sync.rst",
            category="{rec}",
            subcategory="sync",
        ),
        valid_density=report(
            f"{WORK}/report/{{rec}}/valid_density.png",
            caption="../report/valid_density.rst",
            category="{rec}",
            subcategory="reprojection",
        ),
        overlay=report(
            expand(f"{WORK}/report/{{{{rec}}}}/overlay_{{cam}}.png", cam=CAMERAS),
            caption="../report/calibration.rst",
            category="{rec}",
            subcategory="calibration",
        ),
        preview=report(
            expand(f"{WORK}/report/{{{{rec}}}}/preview_{{cam}}.png", cam=CAMERAS),
            caption="../report/preview.rst",
            category="{rec}",
            subcategory="representations",
        ),
    log:
        "logs/qa_figures/{rec}.log",
    threads: 1
    resources:
        mem_mb=256,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/release.py"


rule release_data:
    """release/{version}/: splits, SHA256SUMS, manifest, card, Croissant, stats, QA."""
    input:
        published=lambda w: expand(
            f"{WORK}/publish/{VERSION}/{{rec}}.json",
            rec=[r for r in RECS if r not in CONFIG["release"]["exclude"]],
        ),
        figures=lambda w: expand(
            f"{WORK}/report/{{rec}}/event_rate.png",
            rec=[r for r in RECS if r not in CONFIG["release"]["exclude"]],
        ),
    output:
        sums=f"{RELEASE}/SHA256SUMS",
        manifest=f"{RELEASE}/manifest.json",
        card=f"{RELEASE}/README.md",
        croissant=f"{RELEASE}/croissant.json",
        stats_md=f"{RELEASE}/stats.md",
        stats_json=f"{RELEASE}/stats.json",
        qa=f"{RELEASE}/qa.md",
        splits=expand(f"{RELEASE}/splits/{{split}}.txt", split=["train", "val", "test"]),
        figure=report(
            f"{WORK}/report/release_{VERSION}/stats.png",
            caption="../report/stats.rst",
            category="Release",
        ),
    params:
        version=VERSION,
        rows=lambda w: {r: SEQ[r] for r in RECS if r not in CONFIG["release"]["exclude"]},
        options=CONFIG["release"],
        config=CONFIG,
    log:
        f"logs/release/{VERSION}.log",
    benchmark:
        f"benchmarks/out/release/{VERSION}.tsv"
    threads: 1
    resources:
        mem_mb=1024,
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/release.py"
