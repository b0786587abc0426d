"""tv_rl_tuner."""
