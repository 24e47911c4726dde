# @package _global_
# Hyperparameter search, part of the method as in the paper (which tuned learning rates and reward
# scales over 20,000 agents): Optuna's TPE over a small, explicit space of PPO and reward values,
# one per task (tune.tasks.<task>).
#   python -m pipeline -m +sweep=tune task=push
#   python -m pipeline -m +sweep=tune task=reach hydra.sweeper.n_trials=8 tune.frames=300000
# Each trial trains and evaluates in simulation every space of tune.spaces at tune.frames; the
# objective is their mean simulated success (pipeline/tune.py). Each trial is an MLflow run under the
# sweep's parent run; the best values are in <paths.root>/multirun/optimization_results.yaml and go
# into conf/task/<task>.yaml by hand, with a comment naming this sweep and its budget.
# A value given on the command line (task.ppo.epochs=4) is fixed and leaves the search space.
# A sweep is made in parts: each finished trial appends its line to tune.history, and the next sweep of
# the same search (task, spaces, frames, search space, setup) goes on from those trials, here or on a
# fresh machine (pipeline/tune.py rebuilds the study from them):
#   python -m pipeline -m +sweep=tune task=push hydra.sweeper.n_trials=4   # 4 more trials, then commit
defaults:
  - override /hydra/sweeper: optuna

tune:
  history: docs/bench/tune.jsonl      # one JSON line a finished trial (relative: to the starting directory); null: none
  spaces: ${tune.tasks.${task.name}.spaces}
  frames: ${tune.tasks.${task.name}.frames}
  tasks:
    reach:
      spaces: [jv, cp, mi_delta_jp]   # one joint velocity, one Cartesian position, one delta space
      frames: 500_000                 # a quarter of the default: at 2M every space ends near 100%
      params:                         # in the Optuna sweeper's syntax (its `params`)
        task.ppo.lr: tag(log, interval(1e-4, 1e-3))
        task.ppo.epochs: range(3, 6)  # 3 to 6, inclusive
        task.ppo.init_log_std: interval(-1.5, -0.3)
        task.rewards.length_scale: interval(0.05, 0.3)
        task.rewards.velocity: tag(log, interval(1e-3, 2e-2))
        task.rewards.smoothness: tag(log, interval(2e-3, 0.5))  # 0.3-0.4 made jv transfer, not OI-dJV learn (docs/real_robot.md)
    push:
      spaces: [jv, cp, mi_delta_cp]   # the spaces item 2 of the learning issue measures over 3 seeds
      frames: 6_000_000               # half the default (12M): at 3M, trials 0-3 (today's values among them) ended at 3-6%, which
                                      # 108 episodes cannot tell apart (docs/bench/tune.jsonl, docs/learning.md push item 15)
                                      # A trial chains its episodes from 3M on (task.chain_episodes_after: half of train.frames)
      params:
        task.ppo.lr: tag(log, interval(1e-4, 1e-3))
        task.ppo.epochs: range(3, 10)                  # 3 to 10: at 128 worlds 3 did worse than 5 and 10 better (push item 16),
                                                       # at 256 worlds 5 (push item 29)
        task.ppo.init_log_std: interval(-1.5, -0.3)
        task.rewards.length_scale: interval(0.1, 0.5)   # the hand starts 0.46-0.56 m from the box
        task.rewards.push: interval(2.0, 10.0)          # r_push against r_dist + r_exact
        task.rewards.exact_epsilon: interval(0.04, 0.1)
sweep:
  name: tune
hydra:
  mode: MULTIRUN
  sweep:
    subdir: tune/${task.name}/trial${hydra:job.num}
  callbacks:
    tune_history:
      _target_: pipeline.callbacks.TuneHistoryCallback
  sweeper:
    storage:                  # the study rebuilt from tune.history at the sweep's start (pipeline/tune.py)
      _target_: pipeline.tune.restored_storage
    direction: maximize
    study_name: tune_${task.name}
    n_trials: 20
    n_jobs: 1
    sampler:                  # Optuna's TPESampler, its seed offset by the trials restored from tune.history
      _target_: pipeline.tune.tpe_sampler
      seed: 0
      n_startup_trials: 6
    custom_search_space: pipeline.tune.search_space   # samples tune.tasks.<task>.params
    params: {}
