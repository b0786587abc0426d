"""Baselines to the DDPG tuner: the genetic algorithm (manual weights: tv_controller.params)."""
