"""The workflow on a SLURM cluster: what it asks of one, and a real one to test it on.

- ``resources``: each rule's measured request (``workflow/resources.yaml``), derived from a
  local build's benchmarks with stated margins; a job killed for memory retried with twice as
  much (``retry_mem_mb``).
- ``check``: before the first job is submitted, every job's partition, account and size
  compared with the cluster (``check_slurm``), and the executor plugin's presence
  (``require_executor_plugin``); ``ClusterUnfit`` names what does not fit.
- ``testbed``: a single-node cluster from Debian's packages, all its state under one directory
  (``start``, ``stop``; root only), and what its accounting recorded of each job (``accounting``).
- ``twobuilds``: the release built locally and through the cluster, compared byte for byte
  (``make release-slurm``, and its short and fault forms in tests/cluster).
- ``profile``: the SLURM profile's job groups (a recording's chain of stages is one job);
  ``projection``: a release's wall time on more nodes, from measured jobs.

Only ``resources`` and ``check`` are imported by the workflow; the rest runs on demand.
"""

from mmid.cluster.check import (
    JobRequest,
    Partition,
    check_slurm,
    fit_problems,
    job_requests,
    parse_sinfo,
    require_executor_plugin,
)
from mmid.cluster.resources import RuleResources, load_resources, retry_mem_mb

__all__ = [
    "JobRequest",
    "Partition",
    "RuleResources",
    "check_slurm",
    "fit_problems",
    "job_requests",
    "load_resources",
    "parse_sinfo",
    "require_executor_plugin",
    "retry_mem_mb",
]
