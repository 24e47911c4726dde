# oi_delta_jp: Joint position: q_d = s(a) over the joint range; dq_d is q_d's difference at the controller rate.
# One-step integrator: v_d = clip(v + c a dt), v the feedback measured now.
# Every key is read for every space; a key a space does not use is kept for a complete, uniform schema.
name: oi_delta_jp
base: jp
integrator: one_step
c: 2.5                      # the offset q_d - q realises dq ~ (K/D) (q_d - q) under the JIC: c = velocity_fraction (D/K) / dt = 0.5 * 0.083 * 60 makes joints 1-4 reach jv's velocity bound
velocity_fraction: 0.5      # velocity limit of jv/cv/cp (and IK output) as a fraction of Franka's
torque_fraction: 0.5        # jt: torque range as a fraction of Franka's tau_max
position_min: [0.2, -0.6, 0.0]   # cp: position target box, m (robot base frame)
position_max: [0.8, 0.6, 0.8]
pose_gain: 5.0              # cp: K_p, 1/s
