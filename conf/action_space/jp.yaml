# jp: joint position: q_d = s(a) over the joint range; dq_d is q_d's difference at the controller rate.
defaults:
  - _base
  - _self_
name: jp
base: jp
max_tilt: null              # degrees: the largest tilt of the tool's axis from straight down q_d - q may turn it to (null: any,
                            # the paper's); the CP spaces bound their targets at 30 (docs/action_spaces.md, "Tilt bound")
