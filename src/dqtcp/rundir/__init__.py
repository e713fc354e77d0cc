"""A run folder and what is written to it: the logs, the checkpoint and the pictures drawn from them."""
