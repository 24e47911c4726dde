# oi_delta_jv: jv with the one-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
defaults:
  - jv
  - _self_
name: oi_delta_jv
integrator: one_step
c: 1.0                      # the velocity target changes at most at Franka's acceleration limit, which its rate limiter enforces; at 0.5 the far corners ran out of time (docs/action_spaces.md)
max_tilt: 20                # degrees, a bound jv has not: push seed 0 62% (none) -> 73% (30, least_change) -> 72% (30) -> 84% (20),
tilt_correction: keep_hand_velocity  # reach 96/100/100% -> 100/93/100% at 20 (docs/action_spaces.md, "Tilt bound")
