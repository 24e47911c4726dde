# jt: Joint torque: tau = s(a) + g(q); no feedback loop outside the policy.
# Every key is read for every space; a key a space does not use is kept for a complete, uniform schema.
name: jt
base: jt
integrator: none
c: 1.0                      # delta step bound, in units of the bound of dv/dt (jp: dq_max, jv: ddq_max, cp: v, cv: a)
velocity_fraction: 0.5      # velocity limit of jv/cv/cp (and IK output) as a fraction of Franka's
torque_fraction: 0.5        # jt: torque range as a fraction of Franka's tau_max
position_min: [0.2, -0.6, 0.0]   # cp: position target box, m (robot base frame)
position_max: [0.8, 0.6, 0.8]
pose_gain: 5.0              # cp: K_p, 1/s
