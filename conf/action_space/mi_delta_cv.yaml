# mi_delta_cv: cv with the multi-step integrator: v_d = clip(v_d_prev + c a dt); reset sets v_d = v.
defaults:
  - cv
  - _self_
name: mi_delta_cv
integrator: multi_step
c: 0.5                      # = velocity_fraction: the target (or its rate) moves at most at the same fraction of Franka's limit of dv/dt as jv/cv/cp's velocities
