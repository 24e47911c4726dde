# oi_delta_jv: Joint velocity: dq_d = s(a); q_d integrates dq_d at the controller rate.
# One-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
# Every key is read for every space; a key a space does not use is kept for a complete, uniform schema.
name: oi_delta_jv
base: jv
integrator: one_step
c: 0.5                      # = velocity_fraction: the target (or its rate) moves at most at the same fraction of Franka's limit of dv/dt as jv/cv/cp's velocities
velocity_fraction: 0.5      # velocity limit of jv/cv/cp (and IK output) as a fraction of Franka's
torque_fraction: 0.5        # jt: torque range as a fraction of Franka's tau_max
position_min: [0.2, -0.6, 0.0]   # cp: position target box, m (robot base frame)
position_max: [0.8, 0.6, 0.8]
pose_gain: 5.0              # cp: K_p, 1/s
