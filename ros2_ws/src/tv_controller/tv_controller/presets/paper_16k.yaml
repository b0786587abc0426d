# Alternative CIM reference: the paper's 16000 N/rad cornering stiffness per tyre.
# With lf > lr this reference is OVERSTEERING (K_us < 0, critical speed ~ 98 km/h, inside the test
# range). Above the critical speed the linear model has no steady state; the CIM then takes the
# friction-limited yaw rate mu_nom g / vx in the direction of the steer.
tv_controller:
  w_e: [0.4, 0.02, 1500.0]
  w_df_min: 40.0
  w_df_max: 1000.0
  w_df_manual: [100.0, 100.0, 100.0, 100.0]
  tau_r: 0.1
  mu_nom: 1.0
  reference: paper
  c_alpha_paper: 16000.0
  t_max: null
  antiwindup: true
  antiwindup_tolerance: 1.0
  command_stale_s: 1.5
