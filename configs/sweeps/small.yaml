# A small grid: 2 algorithms x 2 seeds x 2 mu_tors randomization ranges, tiny budgets.
#   pivot-gym sweep --config small                 # the packaged file, on a local Ray instance
#   pivot-gym sweep --config small --address auto  # on an existing cluster
name: small
out: results/sweeps/small
grid:
  algo: [ppo, sac]
  seed: [0, 1]
  mu_tors_range: [[0.5e-3, 1.0e-3], [0.6e-3, 0.7e-3]]
trial:
  timesteps: 2000
  eval_episodes: 4
  eval_conditions: [nominal, randomized]
resources:
  cpus_per_trial: 1
