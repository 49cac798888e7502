# Model-free prescribed-performance controller, thesis section 4.2, Table 5.4 (section 5.4).
# Loaded strictly onto baselines.model_free.ModelFreeParams. Section 5.4.1 sets K_mf = 0.04 (text).
kind: model_free
controller:
  rho_0: 1.0           # Table 5.4: rho_0 = 1 (rad/s, the unit of s)
  rho_inf: 0.05        # Table 5.4: rho_inf = 0.05
  decay: 0.8           # Table 5.4: l = 0.8 (1/s), eq. 2.45
  M: 0.5               # Table 5.4: M = 0.5, eq. 4.15
  K_mf: 0.08           # Table 5.4: K_mf = 0.08; f_n(s_hat=0, rho_inf) = 19.2 N ~ the 18.8 N holding force
  lam: 10.0            # Table 5.4: lambda = 10 (1/s)
  reference: true      # track theta_m with s (4.8)
  force_limit: 50.0    # gripper force limit, N (not in the thesis; applied where s_hat <= -M)
reference:
  lambda0: 2.5         # Table 5.4: lambda0 = 2.5 rad/s
  theta_d_deg: 0.0     # Table 5.4: theta_d = 0 deg (5.4.1 uses -80)
