# Parameters of the DVC pipeline (dvc.yaml): which runs make the study and their budgets.
# Everything else comes from conf/ (Hydra); these values are passed to each stage as overrides.
study:
  root: outputs
  tasks: [reach, push]
  action_spaces: [jt, jp, oi_delta_jp, mi_delta_jp, jv, oi_delta_jv, mi_delta_jv, cp, oi_delta_cp, mi_delta_cp, cv, oi_delta_cv, mi_delta_cv]
  seeds: [0, 1, 2, 3, 4]
  select_top_k: 3          # the best 3 of 5 seeds by final reward go to the real robot
  gap_top_k: 1             # the gap budget for the best of them (its cost: README, "How long the study takes")
  tracking: true           # log to MLflow (tracking.enabled)
  overrides: ""            # more Hydra overrides for every stage, e.g. "train.frames=500000 sim.n_threads=1"
                           # (the training budgets and evaluation episodes are the tasks' own, conf/task/*.yaml:
                           # task.frames, task.eval_episodes)
