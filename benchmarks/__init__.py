"""Benchmarks: scripts that measure, and the results tables they write."""
