# @package _global_
# All 26 (task, action space) combinations, one seed, tiny budgets: does everything run?
#   python -m pipeline -m +sweep=smoke
train:
  frames: 2048
  eval_every: 1
  checkpoint_every: 1
  progress: log
task:
  episode_steps: 30
  ppo:
    n_envs: 16
    steps_per_env: 16
    epochs: 1
    minibatches: 2
eval:
  episodes: 4
  n_envs: 4
sweep:
  name: smoke
  report: true
paths:
  root: outputs/smoke
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      task: reach,push
      action_space: jt,jp,oi_delta_jp,mi_delta_jp,jv,oi_delta_jv,mi_delta_jv,cp,oi_delta_cp,mi_delta_cp,cv,oi_delta_cv,mi_delta_cv
      seed: 0
