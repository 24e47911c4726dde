task:
  name: push
  episode_steps: 300
  success_epsilon: 0.05
  init_noise: 0.05
  goal_low:
  - 0.35
  - -0.25
  - 0.03
  goal_high:
  - 0.7
  - 0.25
  - 0.03
  eval_grid:
  - 3
  - 3
  - 1
  eval_episodes: 108
  object_low:
  - 0.4
  - -0.15
  object_high:
  - 0.6
  - 0.15
  object_half_size: 0.03
  min_goal_distance: 0.1
  max_eval_distance: 0.0
  chain_episodes: true
  chain_episodes_after: 6000000
  frames: 12000000
  network:
  - 256
  - 256
  - 256
  torque_extra_layers:
  - 1024
  - 1024
  rewards:
    distance: 1.0
    length_scale: 0.3
    exact: 1.0
    exact_epsilon: 0.07
    exact_stillness: 1.0
    velocity: 0.005
    smoothness: 0.01
    neutral: 0.01
    limit: 0.1
    push: 5.0
    push_length_scale: 0.1
    push_approach_offset: 0.05
    collision: 1.0
    collision_height: 0.02
  ppo:
    n_envs: 256
    steps_per_env: 32
    epochs: 5
    minibatches: 4
    lr: 0.0003
    gamma: 0.99
    gae_lambda: 0.95
    clip_epsilon: 0.2
    entropy_coef: 0.0
    critic_coef: 0.5
    max_grad_norm: 1.0
    init_log_std: -0.5
    anneal_lr: true
    desired_kl: 0.0
    clip_grad_per_network: false
    normalize_reward: true
action_space:
  name: jt
  base: jt
  integrator: none
  torque_fraction: 0.5
controller:
  stiffness:
  - 600.0
  - 600.0
  - 600.0
  - 600.0
  - 250.0
  - 150.0
  - 50.0
  damping:
  - 50.0
  - 50.0
  - 50.0
  - 50.0
  - 30.0
  - 25.0
  - 15.0
  nullspace_gain: 1.0
  ik_damping: 0.05
sim:
  physics_hz: 120
  policy_hz: 60
  armature: 0.1
  joint_damping: 1.0
  n_threads: 2
  max_joint_speed: 20.0
  safety: false
dr:
  enabled: true
  friction:
  - 0.3
  - 0.7
  mass:
  - 0.2
  - 0.5
real:
  backend: twin
  log_path: null
  select_top_k: null
  select_seeds:
  - 0
  - 1
  - 2
  - 3
  - 4
  gap_top_k: null
  twin:
    physics_hz: 1000
    constraint_hz: 120
    safety:
      enabled: true
      low_pass: true
      rate_limit: true
      cutoff_hz: 5.0
      margin: 1.0
    coulomb_friction:
    - 0.8
    - 0.8
    - 0.6
    - 0.6
    - 0.3
    - 0.3
    - 0.2
    viscous_friction:
    - 0.2
    - 0.2
    - 0.15
    - 0.15
    - 0.1
    - 0.1
    - 0.05
    armature: 0.15
    mass_error: 0.05
    inertia_error: 0.1
    com_error: 0.005
    delay_ms: 2
    q_noise: 0.0001
    dq_noise: 0.001
    torque_saturation: 1.0
    box_friction: 0.8
    box_mass: 0.6
    seeds:
    - 1234
    - 777
    - 4242
tracking:
  enabled: true
  uri: sqlite:///mlflow.db
  experiment: action-space-study
seed: 0
stages:
- eval_real
- replay
- metrics
train:
  frames: 12000000
  checkpoint_every: 10
  eval_every: 10
  torch_threads: 2
  progress: auto
  precision: auto
  stagger_episodes: true
eval:
  episodes: 108
  n_envs: 27
  video: false
  video_episodes: 2
  video_fps: 30
sweep:
  name: none
  finish: false
  finish_stages:
  - eval_real
  - replay
  - metrics
  report: false
tune:
  history: null
  spaces: []
  frames: 0
report:
  out_dir: /tmp/runs/more/report
  robustness_glob: /tmp/runs/more/velocity_limits/*/runs
paths:
  root: /tmp/runs/more
  run_dir: /tmp/runs/more/runs/push/jt/seed0
