# Reach: move the end effector to a goal sampled in a workspace box (paper, appendix).
name: reach
episode_steps: 120          # 2 s at 60 Hz
success_epsilon: 0.03       # m, end effector to goal at episode end
init_noise: 0.05            # rad, uniform noise on q_def at episode start
goal_low: [0.3, -0.35, 0.15]   # m, goal sampling box (robot base frame)
goal_high: [0.65, 0.35, 0.6]   # x <= 0.65: with 0.7 the far corner sat at the edge of the arm's reach
eval_grid: [3, 3, 3]        # evaluation goals: a grid spanning the goal box
eval_episodes: 27           # eval.episodes: each goal of the grid once
chain_episodes: false       # push only (no object here)
frames: 2_000_000            # the default training budget (train.frames), environment steps summed over worlds
network: [512, 256, 128, 64]        # the paper's reach MLP (policy and value)
torque_extra_layers: [1024, 1024]   # jt gets two more layers, as the paper's
rewards:
  distance: 1.0             # lambda_r
  length_scale: 0.1         # sigma of 1 / (1 + (d / sigma)^2), m; 1.0 is the paper's literal formula
  exact: 1.0                # lambda_eps
  exact_epsilon: 0.03       # eps of the exact-reach bonus, m
  velocity: 0.005           # lambda_q
  smoothness: 0.01          # lambda_s
  neutral: 0.01             # lambda_n
  limit: 0.1                # lambda_l
ppo:
  n_envs: 128
  steps_per_env: 32         # frames per batch = n_envs * steps_per_env
  epochs: 5                 # 5 x 4 minibatches: JP reached 80% on the grid after 0.70M frames; with 3 x 2 it had not
  minibatches: 4            # within 1.5M (67% at the end); both rows in docs/bench/learning.jsonl (bench/learning.py)
  lr: 3.0e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_epsilon: 0.2
  entropy_coef: 0.0
  critic_coef: 0.5
  max_grad_norm: 1.0
  init_log_std: -0.5
  anneal_lr: true              # the learning rate falls linearly to 0 over the budget
  desired_kl: 0.0               # > 0 (with anneal_lr false): the rate adapts so each update moves the policy by this KL
  clip_grad_per_network: false  # max_grad_norm bounds actor and critic together
  normalize_reward: true        # rewards over the running std of the return: the critic's loss no longer sets the step (docs/learning.md)
