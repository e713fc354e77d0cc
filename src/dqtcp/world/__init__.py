"""The world: scenarios, the vectorised engine that is the only home of the rules, and observations.

Imports nothing above it; every other layer builds on it (see the README's layout section).
"""
