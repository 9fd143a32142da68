# Run the mmid workflow on a SLURM cluster through Snakemake 9's executor plugin:
#   pip install snakemake-executor-plugin-slurm
#   snakemake --profile profiles/slurm release
# Each rule already declares `threads` and `resources: mem_mb`; the plugin turns them into
# sbatch --cpus-per-task / --mem. Adapt the partition/account below to your cluster
# (or override on the command line: --default-resources slurm_account=myproj).
executor: slurm
jobs: 64                 # jobs queued at once
latency-wait: 60         # shared file systems lag: wait for outputs to appear
retries: 1               # resubmit a job once (node failures)
rerun-incomplete: true   # a killed job's outputs are redone, never trusted
keep-going: true         # one bad recording does not stop the others
printshellcmds: true
default-resources:
  slurm_partition: "cpu"
  slurm_account: "mmid"
  runtime: 60            # minutes
  mem_mb: 2048
  cpus_per_task: 1
set-resources:
  export:
    runtime: 120
  release_data:
    runtime: 60
    mem_mb: 2048
  baseline:              # CycleGAN training: one GPU node
    slurm_partition: "gpu"
    gres: "gpu:1"
    runtime: 480
    mem_mb: 16384
set-threads:
  export: 1
