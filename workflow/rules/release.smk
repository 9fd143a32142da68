# release: the release-wide aggregates and the report figures.
# Release-wide settings (version, splits, card, license) reach only these rules.
from mmid.formats.release_layout import RECORDINGS


rule qa_figures:
    """Per recording, the other stages' QA figures, gathered for snakemake --report."""
    input:
        event_rate=W.qa("{rec}", "event_rate"),
        sync=W.qa("{rec}", "sync"),
        valid_density=W.qa("{rec}", "valid_density"),
        overlay=lambda w: [W.overlay(session_of(w.rec), cam) for cam in CAMERAS],
        preview=[W.qa("{rec}", f"preview_{cam}") for cam in CAMERAS],
    output:
        event_rate=report(
            W.report("{rec}", "event_rate"),
            caption="../report/event_rate.rst",
            category="{rec}",
            subcategory="ingest",
        ),
        sync=report(
            W.report("{rec}", "sync"),
            caption="../report/sync.rst",
            category="{rec}",
            subcategory="sync",
        ),
        valid_density=report(
            W.report("{rec}", "valid_density"),
            caption="../report/valid_density.rst",
            category="{rec}",
            subcategory="reprojection",
        ),
        overlay=report(
            [W.report("{rec}", f"overlay_{cam}") for cam in CAMERAS],
            caption="../report/calibration.rst",
            category="{rec}",
            subcategory="calibration",
        ),
        preview=report(
            [W.report("{rec}", f"preview_{cam}") for cam in CAMERAS],
            caption="../report/preview.rst",
            category="{rec}",
            subcategory="representations",
        ),
    log:
        "logs/qa_figures/{rec}.log",
    benchmark:
        "benchmarks/out/qa_figures/{rec}.tsv"
    threads: RESOURCES["qa_figures"].threads
    resources:
        mem_mb=mem_mb("qa_figures"),
        runtime=runtime("qa_figures"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/release.py"


rule release_data:
    """release/{version}/: splits, SHA256SUMS, manifest, card, Croissant, stats, QA."""
    input:
        published=[W.publish_receipt(VERSION, r) for r in RELEASED],
        figures=[W.report(r, "event_rate") for r in RELEASED],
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
            W.release_report(VERSION, "stats"),
            caption="../report/stats.rst",
            category="Release",
        ),
    params:
        version=VERSION,
        rows={r: SEQ[r] for r in RELEASED},
        options=CONFIG["release"],
        config=CONFIG,
        config_hash=CONFIG_HASH,
    log:
        f"logs/release/{VERSION}.log",
    benchmark:
        f"benchmarks/out/release/{VERSION}.tsv"
    threads: RESOURCES["release_data"].threads
    resources:
        mem_mb=mem_mb("release_data"),
        # its inputs are the publish receipts; it reads the release's recordings
        runtime=runtime("release_data", sized_by=lambda w, i: [f"{RELEASE}/{RECORDINGS}"]),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/release.py"
