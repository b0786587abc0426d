# tv_controller preset "paper" (the default; SPEC §4). SI units.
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
