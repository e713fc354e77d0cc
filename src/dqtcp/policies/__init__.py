"""Policies below the judge: the protocol every policy answers, the baselines, their pilots and the placement program."""
