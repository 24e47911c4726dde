# jv: joint velocity: dq_d = s(a); q_d integrates dq_d at the controller rate.
defaults:
  - _base
  - _self_
name: jv
base: jv
velocity_fraction: 0.5      # velocity limit as a fraction of Franka's
max_tilt: null              # degrees: the largest tilt of the tool's axis from straight down dq_d may turn it to (null: any,
                            # the paper's); the CP spaces bound their targets at 30 (docs/action_spaces.md, "Tilt bound")
tilt_correction: least_change  # how the bound takes the tilting part out of the joint motion: its least change, or
                              # keep_hand_velocity: the change that turns the tool without moving it (docs/action_spaces.md)
