"""Many runs at once: sweeps over settings and their reports."""
