# @package _global_
# The whole study: 13 action spaces x 2 tasks x 5 seeds (the paper's protocol).
#   python -m pipeline -m +sweep=paper
# Each job trains and evaluates in simulation; when the multirun ends, the best 3 of 5 seeds per
# (task, action space) by final training reward are evaluated on the real robot, the best of them
# gets its gap budget, every run gets its metrics, and the report is written
# (pipeline.callbacks.StudyCallback).
stages: [train, eval_sim]
real:
  select_top_k: 3
  gap_top_k: 1
sweep:
  name: paper
  finish: true
  finish_stages: [eval_real, replay, gap, metrics]
  report: true
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      task: reach,push
      action_space: jt,jp,oi_delta_jp,mi_delta_jp,jv,oi_delta_jv,mi_delta_jv,cp,oi_delta_cp,mi_delta_cp,cv,oi_delta_cv,mi_delta_cv
      seed: 0,1,2,3,4
