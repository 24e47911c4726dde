# One run of the study: train -> eval_sim -> eval_real -> replay -> metrics, into paths.run_dir.
# Pick another action space or task with `action_space=X task=Y` (or `+action_space=X`).
defaults:
  - task: reach
  - action_space: jv
  - controller: jic
  - sim: train
  - dr: box
  - real: twin
  - tracking: mlflow
  - override hydra/launcher: parallel
  - _self_

seed: 0
stages: [train, eval_sim, eval_real, replay, metrics]

train:
  frames: ${task.frames}  # the training budget, environment steps summed over worlds (per task: conf/task/*.yaml)
  checkpoint_every: 10    # PPO iterations between checkpoints (a killed run resumes from the last)
  eval_every: 10          # PPO iterations between evaluations on the reach goal grid (train.csv: sr_grid)
  torch_threads: 2
  progress: auto          # auto: a bar on a terminal, log lines otherwise; bar | log | none
  precision: auto         # PPO updates: auto (bf16 where the CPU has AMX or AVX512-BF16, else fp32) | fp32 | bf16
  stagger_episodes: true  # the worlds' first episodes end at random steps, so every rollout mixes episode phases

eval:
  episodes: ${task.eval_episodes}  # per task: reach cycles over the goal grid (27 = 3x3x3); push chains 4 episodes in each of 27 worlds
  n_envs: 27              # worlds evaluated in parallel in simulation
  video: false            # render a few evaluation episodes to video and log them to MLflow
  video_episodes: 2
  video_fps: 30

sweep:                    # set by conf/sweep/*.yaml (+sweep=NAME)
  name: none
  finish: false           # after the multirun: finish_stages for every run (the best real.select_top_k go to the robot)
  finish_stages: [eval_real, replay, metrics]
  report: false           # after the multirun: the report

tune:                     # set by conf/sweep/tune.yaml (+sweep=tune): each trial trains these spaces at this budget
  history: null           # the finished trials' JSON lines, from which a later sweep goes on
  spaces: []
  frames: 0

report:
  out_dir: ${paths.root}/report
  robustness_glob: ${paths.root}/velocity_limits/*/runs   # the velocity-limit sweep's run roots

paths:
  root: outputs
  run_dir: ${paths.root}/runs/${task.name}/${action_space.name}/seed${seed}

hydra:
  callbacks:
    mlflow_sweep:
      _target_: pipeline.callbacks.MlflowSweepCallback
    study:
      _target_: pipeline.callbacks.StudyCallback
  run:
    dir: ${paths.run_dir}/hydra
  sweep:
    dir: ${paths.root}/multirun
    subdir: ${task.name}/${action_space.name}/seed${seed}
  job:
    chdir: false
