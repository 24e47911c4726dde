# jp: joint position: q_d = s(a) over the joint range; dq_d is q_d's difference at the controller rate.
defaults:
  - _base
  - _self_
name: jp
base: jp
max_tilt: 30                # degrees: the largest tilt of the tool's axis from straight down q_d - q may turn it to (null: any,
                            # the paper's): push's JP episodes ended tilted 63-69 degrees; at 30 JP seed 0 rose from 60% to 96%
                            # in eval_sim, its reach 100/100/96% -> 100/100/89% over seeds 0-2 (docs/action_spaces.md, "Tilt bound")
tilt_correction: least_change  # how the bound takes the tilting part out of the joint motion: its least change, or
                              # keep_hand_velocity: the change that turns the tool without moving it (docs/action_spaces.md)
