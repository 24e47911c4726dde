# mi_delta_jv: jv with the multi-step integrator: v_d = clip(v_d_prev + c a dt); reset sets v_d = v.
defaults:
  - jv
  - _self_
name: mi_delta_jv
integrator: multi_step
c: 1.0                      # the velocity target changes at most at Franka's acceleration limit, which its rate limiter enforces; at 0.5 the far corners ran out of time (docs/action_spaces.md)
max_tilt: 20                # degrees, a bound jv has not: push seed 0 34% (none) -> 69% (30, least_change) -> 78% (30) -> 79.6% (20),
tilt_correction: keep_hand_velocity  # reach 100/96/100% -> 93/100/100% at 20 (docs/action_spaces.md, "Tilt bound")
