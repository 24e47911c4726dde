# oi_delta_jv: jv with the one-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
defaults:
  - jv
  - _self_
name: oi_delta_jv
integrator: one_step
c: 0.5                      # = velocity_fraction: the target (or its rate) moves at most at the same fraction of Franka's limit of dv/dt as jv/cv/cp's velocities
