# The mmid workflow on a SLURM cluster, through Snakemake's executor plugin (pinned in
# requirements.lock):   snakemake --profile profiles/slurm release
# Each rule declares its threads, mem_mb and runtime from workflow/resources.yaml (measured, see
# docs/cluster.md); the plugin turns them into sbatch --cpus-per-task / --mem / --time. Before
# the first job is submitted the workflow checks every job's partition, account and size
# against the cluster (mmid.cluster) and stops with a message naming what does not fit.
# A site sets its own partition and account below (or on the command line:
#   --default-resources slurm_partition=short slurm_account=myproj).
executor: slurm
jobs: 64                 # jobs queued at once
latency-wait: 60         # shared file systems lag: wait for outputs to appear
retries: 1               # resubmit a failed job once: a node failure, or a job killed for
                         # memory, which the retry runs with twice its mem_mb
rerun-incomplete: true   # a killed job's outputs are redone, never trusted
keep-going: true         # one bad recording does not stop the others
slurm-no-requeue: true   # Snakemake owns reruns: SLURM must not run a job again behind it
printshellcmds: true
# Job states are read with squeue, not sacct (the plugin's default where accounting is on):
# plugin 2.8.0 takes sacct's "CANCELLED by <uid>", the state of a job someone scancelled, for
# a job still running and waits for it forever. squeue says CANCELLED, and keeps a finished
# job MinJobAge seconds (300 by default; the plugin checks at least every 180 s). The first
# check comes 10 s after a submission; while nothing ends the plugin backs off to 180 s.
slurm-status-command: squeue
seconds-between-status-checks: 10
slurm-init-seconds-before-status-checks: 10
# A recording's chain of stages is one job (a Snakemake group job, one per recording): one
# submission, one wait for the status checks and one pair of Snakemake starts instead of one a
# stage, which bounded the chain's wall time (docs/cluster.md). The group asks for the largest
# threads and mem_mb of its rules and the sum of their runtimes. qa_figures runs beside publish
# and stays a job of its own, so the group needs one CPU. Locally, groups are ignored.
groups:
  - synth=recording
  - ingest=recording
  - sync=recording
  - sync_session=recording
  - calibrate=recording
  - reproject=recording
  - render=recording
  - export=recording
  - publish=recording
default-resources:
  slurm_partition: "cpu"
  slurm_account: "mmid"
set-resources:
  # The CycleGAN baseline on a GPU node. A site names its GPU partition and GRES here; on a
  # cluster without GPUs (the test cluster), run it on the CPU partition instead:
  #   --set-resources baseline:slurm_partition=cpu
  # (given on the command line, --set-resources replaces this whole section).
  baseline:
    slurm_partition: "gpu"
    gres: "gpu:1"
