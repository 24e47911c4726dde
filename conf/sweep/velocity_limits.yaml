# @package _global_
# The paper's robustness figure: one-step vs multi-step delta-JV on push over velocity limits.
#   python -m pipeline -m +sweep=velocity_limits
# Each velocity limit gets its own root, outputs/velocity_limits/vf<value>/, so its runs do not
# overwrite the main study's; the report reads them through report.robustness_glob.
defaults:
  - override /task: push

paths:
  root: outputs/velocity_limits/vf${action_space.velocity_fraction}
report:
  out_dir: outputs/report
  robustness_glob: outputs/velocity_limits/*/runs
sweep:
  name: velocity_limits
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      action_space: oi_delta_jv,mi_delta_jv
      action_space.velocity_fraction: 0.25,0.5,0.75,1.0
      seed: 0,1,2
