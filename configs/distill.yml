# pivot-gym distill: a history policy distilled by DAgger from the privileged teacher (the privileged law on the
# true state, object and contact, through the episode's own gripper inverted: 100 % of 200 PivotEnvHard-v0
# episodes). Keys: pivot_gym.agents.distill.DistillSettings (read strictly: an unknown key exits 2).
#   pivot-gym distill --seed 0 --out runs/student/seed0
PivotEnvHard-v0:
  n_envs: 256              # episodes per iteration (one per env, side by side in one vector env)
  iterations: 10           # the teacher's share halves every iteration (beta_decay), from 1 (the teacher alone)
  beta_decay: 0.5
  # The student's input: the last 30 control periods (300 ms: nine frames of the 30 fps camera), each the
  # observation with the action applied before it. Without the action history a 30-frame student reached at
  # most 34 % of the evaluation episodes (it cannot tell what force it has asked the slow gripper for).
  frame_stack: 30
  net_arch: [256, 256]     # SB3's PPO MlpPolicy (tanh), so the safe form loads it; only the actor is trained
  grad_steps: 4000         # Adam steps per iteration on all the data so far (minibatch MSE to the teacher)
  batch_size: 1024
  learning_rate: 1.0e-3
  eval_episodes: 256       # the student alone, the same seeded episodes every iteration; the best one is kept
