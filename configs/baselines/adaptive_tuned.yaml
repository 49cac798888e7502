# The adaptive controller of section 4.1 with two gains changed for noisy, late sensors (not the
# thesis's: its row is `adaptive`). Loaded strictly onto baselines.adaptive.AdaptiveParams.
# Chosen on PivotEnvRealistic-v0 episodes the benchmark does not play (400 each of --seed 1, 2, 3;
# docs/baselines.md, "A gain set for realistic sensors"): of the thesis gains' `realistic` failures
# (34 of 400) the rate reading's delay (up to 30 ms late, held for up to 33 ms) accounts for 24, its
# noise (1-5 deg/s) for 18, the angle's bias for 17 (they overlap). Halving the rate
# error's weight in s (4.8) and doubling k_s keeps the rate term's gain (k_s w = 23) and doubles the
# angle term's (k_s lam = 460): 98 % there, and 25-27 % less RMS on the suite's other conditions.
kind: adaptive
controller:
  alpha_h: 1.5         # Table 5.2
  alpha_b: 7.5e+3      # Table 5.2 in SI (see adaptive.yaml)
  k_s: 46.0            # 2 x Table 5.2's 23
  lam: 10.0            # Table 5.2, 1/s
  mu_tors: 0.643e-3    # Table 5.2, m N^-gamma
  model: comb
  force_limit: 50.0    # N
  rate_weight: 0.5     # the measured rate error at half weight in s and theta_r_ddot
reference:
  lambda0: 2.5         # Table 5.2, rad/s
  theta_d_deg: 0.0     # Table 5.2
