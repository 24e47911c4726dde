# A physical Franka Research 3 through franky-control (libfranka): eval_real drives the robot.
# `real=franka real.franka.host=<robot ip>`; see docs/real_robot.md (network, FCI, real-time kernel).
backend: franka
log_path: null
select_top_k: null
select_seeds: [0, 1, 2, 3, 4]
gap_top_k: null
twin: {}
franka:
  host: ???                 # the robot's FCI address, e.g. 172.16.0.2 (required)
  dry_run: false            # true: connect, read the state and check it; move nothing
  confirm: true             # the operator confirms each move to an episode's start (false: unattended)
  realtime: enforce         # libfranka refuses a kernel without real-time scheduling; ignore: simulators only
  start_speed: 0.1          # the slow joint motion to each episode's start, fraction of Franka's limits
  joint_margin: 0.05        # rad inside Franka's joint limits, for every target and measured q
  workspace_min: [0.15, -0.6, 0.05]   # m, the tool's box in the robot base frame (reach goals: [0.3,-0.35,0.15]..[0.65,0.35,0.6])
  workspace_max: [0.85, 0.6, 0.9]
  collision_torque: 20.0    # Nm, libfranka's joint collision reflex threshold (franky's default)
  collision_force: 30.0     # N, its Cartesian collision reflex threshold
  connection_timeout_s: 1.0 # no robot state for this long: the connection is lost, the episode aborted
  # The paper's safety layer on the joint targets (all spaces but jt), as conf/real/twin.yaml's.
  safety:
    enabled: true
    low_pass: true
    rate_limit: true
    cutoff_hz: 5.0
    margin: 1.0
  constraint_hz: ${sim.physics_hz}   # constraints judged on the training simulation's clock, as on the twin
