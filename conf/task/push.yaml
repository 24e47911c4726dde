# Push: push a wooden box on the table to a goal on the table (paper, appendix).
name: push
episode_steps: 300          # 5 s at 60 Hz
success_epsilon: 0.05       # m, object to goal at episode end
init_noise: 0.05
goal_low: [0.35, -0.25, 0.03]    # m, goal area on the table (z: the box's centre height)
goal_high: [0.7, 0.25, 0.03]
eval_grid: [3, 3, 1]        # unused by push (its evaluation samples goals and chains episodes)
eval_episodes: 108          # eval.episodes: 4 chained episodes in each of eval.n_envs = 27 worlds (with 27, none chained)
object_low: [0.4, -0.15]    # m, object start area (x, y); starting boxes anywhere in the goal area instead learned
object_high: [0.6, 0.15]    # worse (jv 15%, cp 57% in eval_sim at 6M; docs/learning.md, push item 11)
object_half_size: 0.03      # m, half the box's edge (the scene's box)
min_goal_distance: 0.1      # m, goals at least this far from the object's start
max_eval_distance: 0.0      # m, evaluation resets the object once it is this far outside the goal area: 0, the paper's
                            # "outside of the predefined area" (0.1 kept boxes up to 10 cm beyond it, where none of
                            # jv's 21 such starts in 108 succeeded; docs/learning.md, push item 19)
chain_episodes: true        # training: each box starts where its last episode left it, by the evaluation's rule, from
chain_episodes_after: ${scaled:${train.frames},0.5}  # this many frames on (fresh starts before): half the budget train.frames
                            # (6M of the default 12M; a frames override moves it along). At 6M (chaining from 3M) in eval_sim
                            # jv s0 55% -> 69%, s1 55% -> 62%, cp s1 75% -> 82%, s0 71% -> 69%, MI-dCP s0 37% -> 44% against
                            # none; chained from the start the slow learners fell (jv s0 15%, MI-dCP s0 16%) (docs/learning.md, push item 24)
frames: 12_000_000           # the default training budget (train.frames), environment steps summed over worlds: in eval_sim
                             # seed 0 at 6M -> 12M jv 85% -> 96%, cp 56% -> 92%, MI-dCP 59% -> 52%, a run 3163-3240 s two at a
                             # time (docs/learning.md, push item 31)
network: [256, 256, 256]    # the paper's (1024, 1024, 512, 256, 128) learned no better and updated 6x slower: jv 70% -> 74%,
                            # cp 54% -> 69%, a 6M run of jv 2622 -> 590 s (docs/learning.md, push item 12)
torque_extra_layers: [1024, 1024]
rewards:
  distance: 1.0             # lambda_r, end effector to the point push_approach_offset behind the object
  length_scale: 0.3         # sigma of r_dist (end effector to box): the hand starts 0.46-0.56 m away, where 0.1 is flat
  exact: 1.0
  exact_epsilon: 0.07       # end effector within this of the box's centre: a finger on any face of the box (3 cm + 2.2 cm) is in
  exact_stillness: 1.0      # scale of r_exact's stillness part 1 / (1 + 100 |dq|^2): 1 is the paper's
  velocity: 0.005
  smoothness: 0.01
  neutral: 0.01             # lambda_n: at 0.1 in eval_sim seed 0 OI-dJP 62% -> 87%, OI-dJV 62% -> 92%, JP 60% -> 59%,
                            # MI-dCP 81% -> 68%: no one value for all spaces yet (docs/learning.md, push items 38-39)
  limit: 0.1
  push: 5.0                 # scale of r_push, object to goal: at 2.0 hovering at the box paid more than pushing it (docs/learning.md)
  push_length_scale: 0.1    # sigma of r_push, m
  push_approach_offset: 0.05 # m: r_dist and r_exact aim this far behind the box, away from the goal (0: its centre, the paper's);
                            # at 0 the fingers dragged the box by its top face and pushes stalled 10-12 cm short: in eval_sim
                            # jv s0 33% -> 55%, s1 26% -> 55%, cp s1 54% -> 75%, s0 71% -> 71%, MI-dCP s0 18% -> 37% (docs/learning.md, push item 21)
  collision: 1.0            # lambda_c, end effector below collision_height
  collision_height: 0.02    # m above the table
ppo:
  n_envs: 256               # 8192 frames a batch, 5 epochs of 4 minibatches: half the update per frame of 128 worlds x 10
                            # epochs, and fresher data: in eval_sim at 6M jv s0 69% -> 85%, MI-dCP s0 44% -> 59%, OI-dCV s0
                            # 42% -> 57%, cp s0 69% -> 56%, a run 1457-1579 s against 2549-3313 two at a time (docs/learning.md, push item 29)
  steps_per_env: 32         # reach's 32 steps and lr 3e-4: the hand reached the box in 0.75M frames, with 64 steps x 4
                            # epochs at lr 2e-4 it had not (docs/bench/learning.jsonl, bench/learning.py)
  epochs: 5                 # at 128 worlds 10 beat 5 (MI-dJV s0 6% -> 35%, docs/learning.md push item 16); at 256 only 5 is measured
  minibatches: 4            # of 2048, as before (a bf16 update costs 33 us a sample at 2048, 48 at 1024:
                            # python bench/ppo_update.py --tasks push --minibatch 1024 2048)
  lr: 3.0e-4
  gamma: 0.99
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
