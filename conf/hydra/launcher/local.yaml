# submitit on this machine: the cluster code path, without a cluster
defaults:
  - submitit_local
timeout_min: 60
cpus_per_task: 1
