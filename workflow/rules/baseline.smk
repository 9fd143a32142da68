# The baseline (final rule of the release): a CycleGAN per input modality and event camera,
# trained on the release's train split, chosen on val, evaluated on test (mmid.baseline).


rule baseline:
    """Train and evaluate the CycleGAN baseline on the release; tables, figures, own SHA256SUMS."""
    input:
        sums=f"{RELEASE_DIR}/{VERSION}/SHA256SUMS",
    output:
        report(
            directory(f"{RELEASE_DIR}/{VERSION}/baseline"),
            patterns=["figures/{name}.png"],
            category="Baseline",
        ),
    params:
        release=lambda w, input: str(Path(input.sums).parent),
        options={
            **CONFIG["baseline"],
            "cameras": CONFIG["baseline"]["cameras"] or CAMERAS,
            "work_dir": CONFIG["baseline"]["work_dir"] or f"{WORK}/baseline",
        },
    log:
        f"logs/baseline/{VERSION}.log",
    benchmark:
        f"benchmarks/out/baseline/{VERSION}.tsv"
    threads: CONFIG["baseline"]["threads"]
    resources:
        mem_mb=4000,
    script:
        "../scripts/baseline.py"
