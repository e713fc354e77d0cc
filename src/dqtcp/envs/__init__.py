"""The environment APIs over the engine: Gymnasium, PettingZoo, and the pygame renderer they share."""
