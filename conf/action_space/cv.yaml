# cv: Cartesian velocity: dx_d = s(a) (linear, Euler rates); IK with null-space pull; then as jv.
defaults:
  - _base
  - _self_
name: cv
base: cv
velocity_fraction: 0.5      # Cartesian (and IK output) velocity limit as a fraction of Franka's
