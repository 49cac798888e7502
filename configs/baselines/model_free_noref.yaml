# Model-free controller without a reference trajectory, eq. 4.18, Table 5.5 (section 5.4.2).
kind: model_free
controller:
  rho_0: 6.0           # Table 5.5: rho_0 = 6 (> |e(0)| = 3 * 27 deg = 1.41 rad/s, as 2.45 requires)
  rho_inf: 0.05        # Table 5.5: rho_inf = 0.05
  decay: 1.5           # Table 5.5: l = 1.5 (1/s)
  M: 0.0               # Table 5.5: M = 0 (no negative e tolerated; s_hat = 0 needs infinite force)
  K_mf: 0.05           # Table 5.5: K_mf = 0.05
  lam: 3.0             # Table 5.5: lambda = 3 (1/s), e = lambda (theta - theta_d) + omega
  reference: false     # regulate to theta_d with e (4.18)
  force_limit: 50.0    # gripper force limit, N (not in the thesis)
reference:
  lambda0: 2.5         # unused without a reference (kept: the env's reference model default)
  theta_d_deg: 0.0     # Table 5.5: theta_d = 0 deg
