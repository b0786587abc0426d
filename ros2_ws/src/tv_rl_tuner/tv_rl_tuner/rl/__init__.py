"""The DDPG learner: networks, OU noise, replay buffer, agent update (with its autograd
reference) and checkpoints."""
