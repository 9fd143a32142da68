# The workflow profile: Snakemake loads it on every run of this workflow, the README's
# `snakemake --cores 2 release` and `make release` included, and beside a cluster profile
# (`--profile profiles/slurm`), whose keys it leaves alone.
# A job killed mid-way (SIGKILL, a power loss) leaves outputs Snakemake marks incomplete; the
# next run redoes them instead of refusing to start. Every output is written aside and renamed
# into place whole (mmid.formats.files.atomic_path), so nothing half-written is ever trusted.
rerun-incomplete: true
