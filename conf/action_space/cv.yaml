# cv: Cartesian velocity: dx_d = s(a) (linear, Euler rates); IK with null-space pull; then as jv.
defaults:
  - _base
  - _self_
name: cv
base: cv
velocity_fraction: 0.5      # Cartesian (and IK output) velocity limit as a fraction of Franka's
max_tilt: null              # degrees: the largest tilt of the tool's axis from straight down a rate may turn it to (null: any,
                            # the paper's CV); the CP spaces bound their targets at 30 (docs/action_spaces.md, "Tilt bound")
