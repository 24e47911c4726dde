# jv: joint velocity: dq_d = s(a); q_d integrates dq_d at the controller rate.
defaults:
  - _base
  - _self_
name: jv
base: jv
velocity_fraction: 0.5      # velocity limit as a fraction of Franka's
