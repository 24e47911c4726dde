# mi_delta_cv: Cartesian velocity: dx_d = s(a) (linear, Euler rates); IK with null-space pull; then as jv.
# Multi-step integrator: v_d = clip(v_d_prev + c a dt); reset sets v_d = v.
# Every key is read for every space; a key a space does not use is kept for a complete, uniform schema.
name: mi_delta_cv
base: cv
integrator: multi_step
c: 0.5                      # = velocity_fraction: the target (or its rate) moves at most at the same fraction of Franka's limit of dv/dt as jv/cv/cp's velocities
velocity_fraction: 0.5      # velocity limit of jv/cv/cp (and IK output) as a fraction of Franka's
torque_fraction: 0.5        # jt: torque range as a fraction of Franka's tau_max
position_min: [0.2, -0.6, 0.0]   # cp: position target box, m (robot base frame)
position_max: [0.8, 0.6, 0.8]
pose_gain: 5.0              # cp: K_p, 1/s
