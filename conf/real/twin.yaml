# The "real" robot: a MuJoCo twin at 1 kHz with Franka's safety layer and dynamics that differ from
# the training simulation in documented, seeded ways: docs/real_robot.md.
backend: twin
log_path: null
select_top_k: null          # the paper's sweep sets 3: only the best 3 of 5 seeds by final reward go to the robot
select_seeds: [0, 1, 2, 3, 4]
gap_top_k: null             # the gap stage: the best k of the seeds that go to the robot (null: all)
twin:
  physics_hz: 1000
  # Constraints (ECV) are judged on the training simulation's controller clock, so that sim and twin
  # measure the same thing: position at each 1/120 s window's end, mean velocity and torque over it.
  constraint_hz: ${sim.physics_hz}
  safety:
    enabled: true           # the 5 Hz low-pass filter + rate limiter on the joint targets (all but jt)
    low_pass: true          # each stage alone can be switched off (the gap budget does)
    rate_limit: true
    cutoff_hz: 5.0          # libfranka's default cutoff for its low-pass filter is 100 Hz; the paper used 5 Hz
    margin: 1.0             # rate limits as a fraction of Franka's velocity/acceleration/jerk limits
  coulomb_friction: [0.8, 0.8, 0.6, 0.6, 0.3, 0.3, 0.2]   # Nm; identified Panda joint friction is 0.2-0.9 Nm (Gaz et al. 2019)
  viscous_friction: [0.2, 0.2, 0.15, 0.15, 0.1, 0.1, 0.05]  # Nms/rad, on top of sim's joint damping
  armature: 0.15            # kg m^2 rotor inertia seen at each joint (sim: 0.1; null: the simulation's)
  mass_error: 0.05          # relative std of each link's mass error (seeded), ~ uncertainty of identified masses
  inertia_error: 0.10       # relative std of each link's inertia error
  com_error: 0.005          # m, std of each link's centre-of-mass error
  delay_ms: 2               # actuation delay: torque applied this many ms after it was computed
  q_noise: 1.0e-4           # rad, std of joint position noise (encoder resolution ~ 1e-4 rad)
  dq_noise: 1.0e-3          # rad/s, std of joint velocity noise (Franka filters its encoder-derived velocity)
  torque_saturation: 1.0    # applied torque clipped at this fraction of tau_max
  box_friction: 0.8         # outside the training range [0.3, 0.7] (null: the scene's nominal box)
  box_mass: 0.6             # kg, outside the training range [0.2, 0.5] (null: the scene's nominal box)
  seeds: [1234, 777, 4242]  # one twin per seed, each its own draw of the link errors; eval_real runs on every one
