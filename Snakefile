# mmid: raw robot recordings -> the released multi-modal indoor dataset and its baseline.
#   snakemake --cores 2 release    the whole release, ending with the baseline tables
#   snakemake --cores 2 data       the release without the baseline
# Stages (one rule file each) are documented in docs/ARCHITECTURE.md.

configfile: "config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/synth.smk"
include: "workflow/rules/ingest.smk"
include: "workflow/rules/sync.smk"
include: "workflow/rules/calibrate.smk"
include: "workflow/rules/reproject.smk"
include: "workflow/rules/render.smk"
include: "workflow/rules/export.smk"
include: "workflow/rules/release.smk"
include: "workflow/rules/baseline.smk"


rule release:
    """The complete release: the data, then the baseline evaluation as the final step."""
    input:
        rules.release_data.output,
        rules.baseline.output,
    default_target: True


rule data:
    """The release without the baseline."""
    input:
        rules.release_data.output,
