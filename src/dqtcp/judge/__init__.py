"""What a policy is judged against: the exact oracles, the baseline policies and greedy evaluation."""
