# SAC on PivotEnv-v0, rl-zoo3 format (one section per env id). Keys map strictly onto
# `pivot-gym train` (zoo keys) and stable_baselines3.SAC's constructor; an unknown key raises.
#   pivot-gym train --algo sac
#   python -m rl_zoo3.train --algo sac --env PivotEnv-v0 --gym-packages pivot_gym --conf-file configs/sac.yml
# Fifth session (issue 11): SAC's wall time is its Python per call: ~6 ms per gradient step and ~2.5 ms per
# env step collected one at a time (the kernel is ~0.1 ms), so 4 native envs per call, half a gradient step
# per transition, and 3-step TD targets so that each teaches more (docs/training.md).
PivotEnv-v0:
  n_envs: 4                # 4 transitions per batched env call and policy forward
  n_timesteps: !!float 3e5  # 95 % within ~100k; the rest refines (nominal RMS 0.22 -> 0.11 deg against 1.5e5)
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: !!float 1e-3
  buffer_size: 100000
  learning_starts: 2000
  batch_size: 256
  tau: 0.02
  gamma: 0.98
  train_freq: 1            # every vec step (4 transitions) ...
  gradient_steps: 2        # ... 2 gradient steps: one per 2 transitions
  n_steps: 3               # 3-step returns (SB3's NStepReplayBuffer), cut at episode ends and time limits
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
