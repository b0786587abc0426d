"""The MDP of the paper: observation/action spaces, reward, Gymnasium environment."""
