# oi_delta_jv: jv with the one-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
defaults:
  - jv
  - _self_
name: oi_delta_jv
integrator: one_step
c: 1.0                      # the velocity target changes at most at Franka's acceleration limit, which its rate limiter enforces; at 0.5 the far corners ran out of time (docs/action_spaces.md)
