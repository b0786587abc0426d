# tv_controller preset "envelope" (beyond the paper; docs/design.md): the paper's weights and
# bounds with the friction- and sideslip-aware command interpreter. SI units.
tv_controller:
  w_e: [0.4, 0.02, 1500.0]          # W_E diagonal for (Fx, Fy, Gz) errors (paper)
  w_df_min: 40.0                    # W_df bounds (paper)
  w_df_max: 1000.0
  w_df_manual: [100.0, 100.0, 100.0, 100.0]   # manual / fallback W_df (paper)
  tau_r: 0.1                        # s, Gz* = I_z (r_d - r) / tau_r
  mu_nom: 1.0                       # CIM assumes normal high-friction driving
  reference: plant                  # K_us from the plant's mu = 1 linearisation (understeering)
  c_alpha_paper: 16000.0            # N/rad per tyre, used only with reference: paper
  t_max: null                       # N m; null = the vehicle's T_max
  antiwindup: true                  # back-calculation anti-windup of the accumulated correction
  antiwindup_tolerance: 1.0         # N, |T_act/R_eff| > |f_x| + tol marks a saturated wheel
  command_stale_s: 1.5              # s, older /tv/w_df -> manual weights
  cim: envelope                     # friction- and sideslip-aware CIM (paper: cim: paper)
  yaw_bound_factor: 0.85            # |r_d| <= 0.85 mu_hat g / vx (Rajamani §8.5)
  beta_limit_gain: 0.0125           # s^2/m, beta_lim = atan(k mu_hat g); Rajamani §8.5: 0.02 (scripts/envelope_study.py)
  beta_guard_start: 0.25            # yaw demand falls from |beta| = 0.25 beta_lim to 0 at beta_lim
  mu_min: 0.1                       # lower bound of mu_hat
  mu_tau: 0.05                      # s, estimator time constant while friction is observable
  mu_recover_tau: 10.0              # s, slow return to mu_nom while friction is not observable
  mu_excitation: 0.15               # g, mu = 1 lateral acceleration that makes friction observable
