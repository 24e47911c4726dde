# The training simulation: physics and controller at 120 Hz, the policy at 60 Hz.
physics_hz: 120
policy_hz: 60
armature: 0.1           # kg m^2 per joint: keeps the 120 Hz impedance loop stable
joint_damping: 1.0      # Nms/rad per joint
n_threads: 2            # mujoco.batch threads, the caller's included
max_joint_speed: 20.0   # rad/s; a world beyond it (or with NaN) is flagged unstable and reset
# The robot's safety layer (its 5 Hz low-pass filter and rate limiter: real.twin.safety, or a Franka's)
# on the training targets too. false: as the paper trained ("the rate limiter breaking the Markov
# property"); true: the policy learns behind the layer it meets on the robot (docs/real_robot.md).
safety: false
