# mi_delta_jv: jv with the multi-step integrator: v_d = clip(v_d_prev + c a dt); reset sets v_d = v.
defaults:
  - jv
  - _self_
name: mi_delta_jv
integrator: multi_step
c: 1.0                      # the velocity target changes at most at Franka's acceleration limit, which its rate limiter enforces; at 0.5 the far corners ran out of time (docs/action_spaces.md)
