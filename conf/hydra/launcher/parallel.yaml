# The default multirun launcher: joblib on this machine. Each job already uses sim.n_threads +
# train.torch_threads threads, so on 2 cores one job at a time is fastest (compare
# bench/sweep.py --quick --jobs 1 with --jobs 2); raise n_jobs on bigger machines.
defaults:
  - joblib

n_jobs: 1
