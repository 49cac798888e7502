# Robust SAC (issue 13): PivotEnvRealistic-v0 with mu_tors randomized wider (see configs/ppo_robust.yml),
# fine-tuned from the ideal-sim SAC policy (a two-stage curriculum):
#   pivot-gym train --algo sac --env PivotEnvRealistic-v0 --config configs/sac_robust.yml \
#       --init-from agents/pretrained/sac --seed 0 --out runs/robust-sac/seed0
PivotEnvRealistic-v0:
  n_envs: 1
  n_timesteps: !!float 5e4
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: !!float 3e-4   # fine-tuning: a third of the ideal config's 1e-3
  buffer_size: 100000
  learning_starts: 256          # SB3 acts uniformly at random until then: keep that short, the policy is trained
  batch_size: 256
  tau: 0.02
  gamma: 0.98
  train_freq: 4
  gradient_steps: 4
  # The entropy coefficient is not part of the policy weights: started at SB3's 1.0 it would first push the
  # loaded, near-deterministic policy towards random actions. Start it where the ideal run ended (0.03).
  ent_coef: auto_0.03
  policy_kwargs:
    net_arch: [64, 64]          # must equal the --init-from policy's
  env_kwargs:
    # randomize replaces the preset's whole mapping (gym.make merges keyword arguments one level deep), so the
    # preset's physical ranges are restated here; tests/test_train_config.py checks they equal presets.py's.
    randomize:
      mass: [0.04365, 0.05335]          # kg, Table 3.1 +-10 %
      l_center: [0.10998, 0.13442]      # m, Table 3.1 +-10 %
      inertia: [0.0009576, 0.0011704]   # kg m^2, Table 3.1 +-10 %
      mu: [0.40, 0.55]
      gamma: [0.25, 0.3333333333333333]
      mu_tors: [0.35e-3, 1.35e-3]       # m N^-gamma: the preset's 0.5e-3-1.0e-3 widened past low and high
