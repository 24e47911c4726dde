# Joint impedance controller shared by every action space but jt: tau = K (q_d - q) + D (dq_d - dq) + g(q).
# Gains of libfranka's joint impedance example; the same in the training simulation and on the robot.
stiffness: [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0]   # K, Nm/rad
damping: [50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0]           # D, Nms/rad
nullspace_gain: 1.0     # k_n of the IK null-space pull towards q_def, 1/s (cp, cv)
ik_damping: 0.05        # damping of the pseudo-inverse J^T (J J^T + d^2 I)^-1 (cp, cv)
