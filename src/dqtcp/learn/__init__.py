"""Learning: the Q-networks and DQN agent, replay, grid symmetries, the learners and the training loop."""
