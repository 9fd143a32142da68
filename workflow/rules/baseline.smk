# The baseline (final rule of the release): a CycleGAN per input modality and event camera,
# trained on the release's train split and reported as baseline.protocol says (mmid.baseline),
# read through mmid.dataset.ReleaseDataset.


BASELINE_CAMERAS = CONFIG["baseline"]["cameras"] or CAMERAS


rule baseline:
    """Train and evaluate the CycleGAN baseline on the release; tables, figures, own SHA256SUMS."""
    input:
        sums=f"{RELEASE_DIR}/{VERSION}/SHA256SUMS",
    # Files, not a directory output: Snakemake would drop its .snakemake_timestamp marker
    # into a directory output, and every file of the release must be listed in a checksum file.
    output:
        sums=f"{RELEASE}/baseline/SHA256SUMS",
        metrics=f"{RELEASE}/baseline/metrics.csv",
        tables=f"{RELEASE}/baseline/tables.md",
        training=f"{RELEASE}/baseline/training.csv",
        summary=f"{RELEASE}/baseline/baseline.json",
        figures=report(
            expand(f"{RELEASE}/baseline/figures/{{kind}}_{{cam}}.png",
                   kind=["qualitative", "losses"], cam=BASELINE_CAMERAS),
            category="Baseline",
        ),
    params:
        release=lambda w, input: str(Path(input.sums).parent),
        out_dir=lambda w, output: str(Path(output.sums).parent),
        section=CONFIG["baseline"],
        cameras=BASELINE_CAMERAS,
        work_dir=W.baseline,
    log:
        f"logs/baseline/{VERSION}.log",
    benchmark:
        f"benchmarks/out/baseline/{VERSION}.tsv"
    # torch's threads, plus the DataLoader's worker processes
    threads: CONFIG["baseline"]["threads"] + CONFIG["baseline"]["workers"]
    resources:
        mem_mb=mem_mb("baseline"),
        runtime=runtime("baseline"),
    conda:
        "../envs/mmid.yaml"
    script:
        "../scripts/baseline.py"
