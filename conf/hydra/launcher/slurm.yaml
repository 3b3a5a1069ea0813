# a Slurm cluster through submitit: one array task per job; adjust partition/account to your site
defaults:
  - submitit_slurm
timeout_min: 120
cpus_per_task: 1
mem_gb: 4
nodes: 1
tasks_per_node: 1
array_parallelism: 256
partition: null
