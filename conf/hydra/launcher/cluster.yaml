# SLURM through hydra-submitit-launcher: `python -m pipeline -m +sweep=paper hydra/launcher=cluster`.
# One job per (task, action space, seed); set partition/account for your cluster on the command line,
# e.g. hydra.launcher.partition=gpu hydra.launcher.account=myproject.
defaults:
  - submitit_slurm

timeout_min: 60           # one run at the default budget takes ~3 min on 2 cores; push runs are slower
cpus_per_task: 2          # sim.n_threads + train.torch_threads share them
mem_gb: 8
tasks_per_node: 1
nodes: 1
array_parallelism: 130    # the whole paper sweep at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
