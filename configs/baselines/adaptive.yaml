# Adaptive controller, thesis section 4.1, parameters of Table 5.2 (second values: adaptation on).
# SI units. Loaded strictly onto baselines.adaptive.AdaptiveParams (unknown key -> error).
kind: adaptive
controller:
  alpha_h: 1.5         # Table 5.2: alpha_h = 0 or 1.5 (sections 5.2.x use 0)
  # Table 5.2 prints alpha_b = 7.5e-3; we use 7.5e+3 (= 7.5e-3 * 1e6). Reason: b = -1/(2 mu_tors)
  # scales as 1/length and tau_g as length, so alpha_b scales as 1/length^2, while h = I/(2 mu_tors)
  # and hence alpha_h carry no length unit. The printed pair is consistent with torques in N*mm
  # (mu_tors = 0.643 N*mm/N^1.3): alpha_b(SI) = alpha_b(mm) * 1000^2. With 7.5e-3 in SI, b_hat moves
  # by ~1e-5 of itself in 8 s, mu_tors_hat stays at 0.85e-3 and section 5.3.1 repeats 5.2.2 (ends
  # 2.7 deg below the goal) instead of "reaching the value of the contact model in around 5 s".
  # 7.5e+3 reproduces that (within 2 % at 2.5 s, 0.1 % at 5 s); 7.5e+2 has not converged by 8 s,
  # 2.5e+4 converges in 0.5 s. See docs/baselines.md (alpha_b sweep).
  alpha_b: 7.5e+3      # sections 5.2.x use 0
  k_s: 23.0            # Table 5.2: k_s = 23
  lam: 10.0            # Table 5.2: lambda = 10 (1/s), eq. 4.8
  mu_tors: 0.643e-3    # Table 5.2: the controller's own estimate (5.2.2/5.3.1 set 0.85e-3), m N^-gamma
  model: comb          # h/b parameterization (4.6/4.7) for init and mu_tors_hat: simpl | rot | comb
  force_limit: 50.0    # gripper force limit, N (not in the thesis; = PivotEnv-v0's default)
  rate_weight: 1.0     # eq. 4.8 as printed: the measured rate error at full weight (not in the thesis)
reference:
  lambda0: 2.5         # Table 5.2: lambda0 = 2.5 rad/s, eq. 4.1
  theta_d_deg: 0.0     # Table 5.2: theta_d = 0 deg (5.3.3 uses -80)
