"""The DDPG learner: networks, OU noise, replay buffer, agent update and checkpoints."""
