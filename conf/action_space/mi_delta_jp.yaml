# mi_delta_jp: jp with the multi-step integrator: v_d = clip(v_d_prev + c a dt); reset sets v_d = v.
defaults:
  - jp
  - _self_
name: mi_delta_jp
integrator: multi_step
c: 0.5                      # = velocity_fraction: the target (or its rate) moves at most at the same fraction of Franka's limit of dv/dt as jv/cv/cp's velocities
max_tilt: null              # no tilt bound, though jp has one: MI-dJP passes push without it (95%, seed 0), its successes upright
