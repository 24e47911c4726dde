# cp: Cartesian pose: x_d = s(a) (position in a box, 6D rotation); dx_d = K_p (x_d - x); then as cv.
defaults:
  - _base
  - _self_
name: cp
base: cp
velocity_fraction: 0.5      # Cartesian (and IK output) velocity limit as a fraction of Franka's
position_min: [0.2, -0.6, 0.0]   # position target box, m (robot base frame)
position_max: [0.8, 0.6, 0.8]
pose_gain: 5.0              # K_p, 1/s
max_tilt: 30                # degrees: the largest tilt of the tool's axis from straight down a target may ask (null: any,
                            # the paper's): push's failures ended tilted 63-89 degrees; at 30 MI-dCP seed 0 52% -> 81%,
                            # cp 92% -> 91% in eval_sim (docs/action_spaces.md, "Tilt bound")
