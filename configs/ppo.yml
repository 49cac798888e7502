# PPO on PivotEnv-v0, rl-zoo3 format (one section per env id). Keys map strictly onto
# `pivot-gym train` (zoo keys) and stable_baselines3.PPO's constructor; an unknown key raises.
#   pivot-gym train --algo ppo
#   python -m rl_zoo3.train --algo ppo --env PivotEnv-v0 --gym-packages pivot_gym --conf-file configs/ppo.yml
# Tuned for the native vector env on 2 cores: 64 envs in one kernel call, short rollouts made to learn by staggered
# starts, few large minibatches. 95 % success after ~600k steps, 1.5 P (docs/training.md, "ppo"); the settings
# compared with it are in docs/what-we-tried.md ("PPO rollout shape and staggered starts").
PivotEnv-v0:
  n_envs: 64               # one batched kernel call steps all 64; SB3's per-step overhead is paid once for 64
  n_timesteps: !!float 3e6  # the budget (and the learning rate's decay); the stop below ends seed 0's run at 800k
  policy: MlpPolicy
  normalize: true          # VecNormalize(obs and reward); statistics saved with the model
  # Env i's first episode is cut after (i + 1) * 600 / 64 steps, so the 64 envs run at phases spread over the
  # episode: without it every env is at the same moment of the task and a 32-step rollout teaches one moment.
  vec_env_wrapper: pivot_gym.agents.stagger.StaggeredStart
  # Stop once done: every 40k steps the deterministic policy plays the same 50 seeded episodes of this env (mu_tors
  # over the training range, exact readings: the benchmark's `randomized`), and two evaluations in a row with
  # >= 95 % success end the run. Seed 0 passes at 760k and 800k; the other 2.2M steps refine the tracking (nominal
  # RMS 0.23 -> 0.12 deg) at 4x the time. An evaluation costs about a fifth of 20k training steps: every 40k
  # halves that for a stop later by 20k steps on average. These are the run's only evaluations (no periodic one
  # unless --eval-freq asks): the best of them writes the best_* files. `--timesteps N` trains exactly N steps,
  # without the stop.
  callback:
    - pivot_gym.agents.callbacks.StopAtSuccess: {success: 0.95, evaluations: 2, episodes: 50, every: 40000}
  n_steps: 32              # 64 x 32 = 2048 steps per update, each env's share spanning 0.32 s of its episode
  batch_size: 512          # 4 minibatches per epoch
  n_epochs: 5              # 20 gradient steps per 2048 samples (80 with 8 envs x 256, batch 256, 10 epochs)
  gamma: 0.99              # ~1 s horizon at the 10 ms control period
  gae_lambda: 0.95
  learning_rate: lin_5e-4  # larger steps for the 4x fewer updates (lin_1e-3 got there as fast but its final policies
                           # were less stable, docs/what-we-tried.md); linear decay to 0: the final policy is converged
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0     # force control wants a fairly precise policy from the start
